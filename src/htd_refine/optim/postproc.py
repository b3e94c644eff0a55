"""Contact post-processing (paper Sec. 3.3, "Post-Processing"): pin stationary feet and hands, then IK.

Stationary probability, per contact point and frame: ``p_s = max(0, 1 − ‖V^t‖ / ξ_v)``,
ξ_v = 0.1 m/s.

How we read the target formula ``Ĵ^t = p_s J^t + (1 − p_s) J^{t+1}``: as a contact lock run
forward in time, ``Ĵ^{t+1} = p_s^{t+1} Ĵ^t + (1 − p_s^{t+1}) J^{t+1}`` with ``Ĵ^0 = J^0``. A
point that is stationary (p_s = 1) keeps the previous target, so during a run of stationary
frames the target stays where the contact began; a moving point (p_s = 0) follows the
motion; in between the two blend, which releases the lock smoothly. (Read literally, with
p_s = 1 the target would just be the current position, and nothing would be pinned.)

Defaults beyond the paper (issue 10, real GVHMR demos' slow-foot drift): the feet's p_s saturates,
``clamp(g·p_s, 0, 1)`` with g = ``lock_gain`` = 1.4 across the camera ray and ``depth_gain`` = 1.4
along it (:func:`split_targets`), so a steady slow drift is held instead of followed; the wrists
keep the paper's p_s. Issue 21, round 2: the feet's speeds are low-passed (``speed_sigma``) and along the
ray their ξ is ``depth_xi_v`` = 0.3 m/s, the hold at most ``depth_hold_max`` = 0.1 m. ``lock="run"`` pins
hysteresis contact runs at their median instead (:func:`contact_runs`, :func:`run_targets`; an option).

Contact points: COCO ankles and wrists and the body's four foot points (toes, heels; they
use the speed of the ankle on their side).

Speeds: from the velocity cues when there are any. The cues are camera-space (eq. 3), so
a moving camera makes a planted foot look like it moves; by default (``speed_frame="world"``)
we remove the camera motion: the cue predicts the point's position in camera t as
``J_c^{t−1} + V̂^t/fps`` (``J_c^{t−1}`` from the refined motion), which we map to the world and
difference with the refined ``J_w^{t−1}``. For a static camera this is just ``‖V̂^t‖``;
``speed_frame="camera"`` uses ``‖V̂^t‖`` literally, as the paper writes it. Without velocity
cues the refined motion's own world speeds are used.

IK: a short optimisation over pose and root (shape fixed) — L-BFGS with a strong-Wolfe line
search (≤ 100 iterations) after the Adam refinement, banded Gauss–Newton/LM (:mod:`.ik_gn`) after
the "lm" solver (``PostprocConfig.optimizer="auto"``; Adam also available) — of
``w_contact·E_contact + w_keep·E_keep + w_smooth·E_smooth + w_param·E_param`` with, all summed
over points and averaged over frames (m², rad²):

* E_contact = ‖P_k^t − Ĵ_k^t‖² on the contact points;
* E_keep = ‖X^t − X_ref^t‖² on all skeleton joints and COCO-17 keypoints (stay close to the
  refined motion);
* E_smooth = ‖Δ³(X − X_ref)‖²: the correction itself is smooth in time, so locking does not
  add jitter, while the refined motion's own detail is untouched;
* E_param = ‖q − q_ref‖² on (θ, Γ, τ).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional, Union

import numpy as np
import torch

from ..conventions import camera_centres
from .contacts import COCO_CONTACTS as COCO_CONTACTS  # re-exported: postproc names the contact points
from .contacts import (
    CONTACT_NAMES,
    FEET_IDX,
    XI_V,
    contact_points,
    contact_runs,
    contact_speeds,
    run_targets,
    sliding,
    split_targets,
    stationary_probability,
)
from .contacts import FOOT_POINT_SPEED_FROM as FOOT_POINT_SPEED_FROM
from .contacts import contact_targets as contact_targets


@dataclass
class PostprocConfig:
    """Contact lock and IK settings (weights per m² or rad², see the module docstring)."""

    xi_v: float = XI_V
    hands: bool = True
    #: lock the COCO ankles too (False: only the four foot points; the foot may then roll about
    #: its planted toe–heel line, so the ankle can still follow its 2D detection)
    ankles: bool = True
    speed_frame: str = "world"  # "world" (camera motion removed) or "camera" (paper literal)
    #: "cues+motion" (default): a point is as stationary as the *lower* of its cue speed and the
    #: refined motion's own world speed says; "cues": the cue alone (the paper). Why: PVA-Net's speed
    #: error exceeds ξ_v, so the cue alone misses a standing person's contacts (docs/optimizer.md §6).
    speed_source: str = "cues+motion"
    #: "lbfgs" (strong Wolfe), "adam", or "gn": banded Gauss–Newton/LM (:mod:`.ik_gn`), what
    #: refine() uses with ``solver="lm"``; "auto" = "gn" there and "lbfgs" with Adam
    optimizer: str = "auto"
    iters: int = 100  # L-BFGS: max iterations; Adam: steps; GN: max full iterations (capped at 5)
    lr: float = 2e-3  # Adam only
    decay_at: Optional[int] = None  # Adam only; default: 3/4 of iters
    w_contact: float = 1e4
    w_keep: float = 1e2
    #: 1e3 (was 1e2): with the stronger foot lock the correction's release steps showed as jitter at 1e2
    #: (figures: docs/optimizer.md §6, "IK")
    w_smooth: float = 1e3
    w_param: float = 10.0
    #: gain g of a saturating lock ``p_s = clamp(g·(1 − v/ξ_v), 0, 1)`` of the feet (ankles, toes,
    #: heels); 1 = the paper's p_s. g > 1 holds slowly drifting feet harder (at g = 1 the forward lock
    #: follows a steady drift) at some cost in reprojection. 1.4: the smallest gain whose drift is below
    #: GVHMR's on both real demos with both solvers (tables: docs/optimizer.md §6, "Lock gain").
    lock_gain: float = 1.4
    #: gain of the lock *along the camera ray* (depth); None = ``lock_gain`` (an isotropic lock).
    #: Otherwise the target's component along the ray from the camera centre to the point comes
    #: from a lock of this gain and the components across it from ``lock_gain`` (:func:`split_targets`).
    depth_gain: Optional[float] = 1.4
    #: gain of the wrists' lock (isotropic). 1 = the paper's: a stronger lock on slowly moving hands
    #: measurably raised the benchmark's jitter and MPJAE; the drift it is for is the feet's
    hand_gain: float = 1.0
    #: streaming: the first ``fixed_frames`` frames are held (their contact targets still anchor the lock)
    fixed_frames: int = 0
    #: "recursive" (default): the paper's forward lock ``Ĵ^t = p Ĵ^{t−1} + (1 − p) J^t`` (follows a
    #: steady slow drift); "run": a contact *run* (hysteresis on the speed: it starts below
    #: ``run_enter·ξ_v`` and lasts until the speed exceeds ξ_v, at least ``run_min_frames`` long) pins
    #: the point at the run's median position, blended in and out over ``run_blend`` frames
    #: (:func:`run_targets`)
    lock: str = "recursive"
    run_enter: float = 0.5
    run_min_frames: int = 4
    run_blend: int = 3
    #: share of the way to the run's median the target goes (1 = planted; less keeps part of the
    #: refined motion, which follows the 2D detections)
    run_strength: float = 1.0
    #: issue 21 (:mod:`.ground`): the recursive lock lets go at most this fast (m/s): a held foot returns
    #: to the refined motion over several frames instead of jumping back in one (a pop). None = the paper's
    release_speed: Optional[float] = 0.07
    #: ground for the feet: "auto" (robust plane fit to the planted feet), None (off), or a level height (m)
    ground: Union[str, float, None] = "auto"
    #: planted feet within ``ground_band`` (m) of the ground are brought onto it beyond ``ground_snap_tol``,
    #: the shift eased over ``ground_blend_sigma`` frames; ``ground_clamp``: no foot point below the ground
    ground_band: float = 0.05
    ground_snap_tol: float = 0.01
    ground_blend_sigma: float = 3.0
    ground_clamp: bool = True
    #: contact from the ground: a foot whose lowest point is within ``ground_contact_height`` (m) of the
    #: ground also locks with weight ``clamp(g (1 − v / speed))``, v its own refined speed, so a foot on the
    #: floor that the (noisy) cue speed misses is still held; None = off. On the lock along the camera ray only
    #: (``ground_contact_depth_only``): depth costs no reprojection (figures: docs/optimizer.md, "Feet on the ground")
    ground_contact_speed: Optional[float] = 0.3
    ground_contact_height: float = 0.02
    ground_contact_depth_only: bool = True
    #: issue 21, round 2 (figures: docs/optimizer.md, "Contact detection"): the feet's velocity vectors (cue
    #: and motion) are low-passed over ``speed_sigma`` frames (Gaussian) before their speed is taken
    #: (:func:`~.contacts.smooth_feet`; 0 = per frame: the simulated and real cue noise is per frame, a step's
    #: velocity is not); the feet's stationary probability uses ``foot_xi_v`` (m/s; None = ``xi_v``)
    speed_sigma: float = 1.5
    foot_xi_v: Optional[float] = None
    #: the feet's ξ (m/s) of the lock along the camera ray (depth; None = as across it): 0.3 holds the planted
    #: feet the noisy cues miss, where holding costs no reprojection (across it, 0.15–0.2 cost real demo 2
    #: +5–8 % reprojection)
    depth_xi_v: Optional[float] = 0.3
    #: the depth lock holds a foot at most this far (m) from the refined motion (None = no limit): a foot the
    #: motion carries further is not standing (without it a bad-camera clip's WA-MPJPE rose 153 → 166 mm)
    depth_hold_max: Optional[float] = 0.1

    def as_dict(self) -> dict:
        return asdict(self)


def _hold(q: dict, n: int) -> None:
    """Zero the gradient of the first ``n`` frames (held fixed, :attr:`PostprocConfig.fixed_frames`)."""
    if n > 0:
        for v in q.values():
            if v.grad is not None:
                v.grad[:n] = 0


#: the "gn" contact IK's stopping tolerance (relative decrease of its energy), offline as in a stream window.
#: 1e-5, was 1e-6: on the 1,000-frame walk 1e-6 built a second Gauss–Newton system (42 % of the IK's CPU) for a
#: 4e-5 relative decrease (joints ≤ 0.13 mm); the bench's metrics and the real demos' figures did not move
#: beyond float noise (``python benchmarks/ik_second_system.py``, docs/long.md, issue 22 round 6)
IK_FTOL = 1e-5


def contact_ik(
    body, params: dict, betas, targets: torch.Tensor, p: torch.Tensor, config: PostprocConfig = PostprocConfig(),
    X_ref: Optional[torch.Tensor] = None, ftol: Optional[float] = None,
) -> tuple[dict, dict]:
    """IK toward contact targets. params: ``body_pose``, ``global_orient``, ``transl`` tensors (refined).

    targets (T,8,3) m, p (T,8). X_ref: the refined params' joints then COCO-17 (T,J+17,3), if the caller has
    them (one forward pass fewer). ftol: the "gn" IK's stop (None: :data:`IK_FTOL`). Returns (new params, stats).
    """
    ref = {k: v.detach() for k, v in params.items()}
    if X_ref is None:
        with torch.no_grad():
            o = body(ref["global_orient"], ref["body_pose"], ref["transl"], betas)
            X_ref = torch.cat((o.joints, o.coco17), dim=1)
    q = {k: v.clone().requires_grad_(True) for k, v in ref.items()}
    mask = (p > 0).any(0)  # contact points that are ever stationary
    w_c = torch.where(mask, 1.0, 0.0).to(targets)
    T = targets.shape[0]

    def objective():
        o = body(q["global_orient"], q["body_pose"], q["transl"], betas)
        X = torch.cat((o.joints, o.coco17), dim=1)
        e_contact = ((contact_points(o) - targets).square().sum(-1) * w_c).sum(-1).mean()
        dX = X - X_ref
        e_keep = dX.square().sum((-1, -2)).mean()
        if T > 3:
            d3 = dX[3:] - 3 * dX[2:-1] + 3 * dX[1:-2] - dX[:-3]
            e_smooth = d3.square().sum((-1, -2)).mean()
        else:
            e_smooth = X.new_zeros(())
        e_param = sum((q[k] - ref[k]).square().sum(-1).mean() for k in q)
        loss = (
            config.w_contact * e_contact
            + config.w_keep * e_keep
            + config.w_smooth * e_smooth
            + config.w_param * e_param
        )
        return loss, e_contact, e_keep

    optimizer = "lbfgs" if config.optimizer == "auto" else config.optimizer
    if optimizer == "gn":
        return _contact_ik_gn(body, ref, betas, X_ref, targets, w_c, config, IK_FTOL if ftol is None else ftol)
    if optimizer == "lbfgs":
        # The IK problem is smooth and nearly quadratic: L-BFGS reaches its optimum in a
        # few dozen steps, where Adam's per-parameter steps also drag the root along.
        opt = torch.optim.LBFGS(
            list(q.values()),
            lr=1.0,
            max_iter=config.iters,
            history_size=20,
            tolerance_grad=1e-9,
            tolerance_change=1e-12,
            line_search_fn="strong_wolfe",
        )

        def closure():
            opt.zero_grad(set_to_none=True)
            loss = objective()[0]
            loss.backward()
            _hold(q, config.fixed_frames)
            return loss

        opt.step(closure)
    elif optimizer == "adam":
        opt = torch.optim.Adam(list(q.values()), lr=config.lr)
        decay_at = config.decay_at if config.decay_at is not None else round(0.75 * config.iters)
        for it in range(config.iters):
            if it == decay_at:
                for g in opt.param_groups:
                    g["lr"] = config.lr * 0.1
            opt.zero_grad(set_to_none=True)
            objective()[0].backward()
            _hold(q, config.fixed_frames)
            opt.step()
    else:
        raise ValueError(f"postproc optimizer must be 'auto', 'gn', 'lbfgs' or 'adam', got {config.optimizer!r}")
    with torch.no_grad():
        _, e_contact, e_keep = objective()
    stats = {"ik_iters": config.iters, "ik_contact_m2": float(e_contact.detach()), "ik_keep_m2": float(e_keep.detach())}
    return {k: v.detach() for k, v in q.items()}, stats


def _contact_ik_gn(body, ref: dict, betas, X_ref, targets, w_c, config: PostprocConfig,
                   ftol: float = IK_FTOL) -> tuple[dict, dict]:
    """The IK by banded Gauss–Newton/LM in float64 (:mod:`.ik_gn`)."""
    from .body64 import as_float64_body
    from .ik_gn import IKProblem
    from .lm_memo import EnergyMemo
    from .solver_lm import LMSettings, lm_solve

    f64 = torch.float64
    D = ref["body_pose"].shape[1]
    x0 = torch.cat([ref[k].to(f64) for k in ("body_pose", "global_orient", "transl")], dim=1)
    prob = IKProblem(
        as_float64_body(body),
        D,
        None if betas is None else betas.to(f64),
        x0,
        X_ref.to(f64),
        targets.to(f64),
        w_c.to(f64),
        config.w_contact,
        config.w_keep,
        config.w_smooth,
        config.w_param,
        fixed_frames=int(config.fixed_frames),
    )
    # Nearly quadratic (small corrections): chord steps from the first factorisation on.
    memo = EnergyMemo(prob)  # the last point's terms without another forward pass
    x, info = lm_solve(prob, LMSettings(max_iters=max(1, min(config.iters, 5)), ftol=ftol, chord_below=2.0), memo=memo)
    with torch.no_grad():
        _, terms = memo.terms(x)
    memo.forget()
    dt = ref["transl"].dtype
    new = {"body_pose": x[:, :D].to(dt), "global_orient": x[:, D : D + 3].to(dt), "transl": x[:, D + 3 :].to(dt)}
    stats = {
        "ik_iters": info["iters"],
        "ik_full_iters": info["full_iters"],
        "ik_optimizer": "gn",
        "ik_stop": info["stop"],
        "ik_contact_m2": float(terms["contact"]),
        "ik_keep_m2": float(terms["keep"]),
    }
    return new, stats


def _apply_ground(
    P_np: np.ndarray, p_np: np.ndarray, targets: torch.Tensor, fps: float, config: PostprocConfig, resolved=None
) -> dict:
    """Ground of the contacts and, when it is used, targets with the feet on it (:mod:`.ground`)."""
    from .ground import ground_targets, resolve_ground

    ground, info = resolved if resolved is not None else resolve_ground(config.ground, P_np[:, 4:8], p_np[:, 4:8], fps)
    info = dict(info)
    if ground is not None and info["used"]:
        tg, st = ground_targets(
            targets.cpu().double().numpy(),
            p_np,
            ground,
            config.ground_band,
            config.ground_snap_tol,
            config.ground_blend_sigma,
            config.ground_clamp,
        )
        info.update(st, _targets=tg)
    return info


def _lock_weights(o, fps: float, R_w2c, t_w2c, vel_hat, config: PostprocConfig):
    """(contact points P (T,8,3), speeds (T,8) m/s, lock weights p across the ray, pd along it; pd is p when
    the lock is isotropic)."""
    P = contact_points(o)
    sg = config.speed_sigma
    speed = contact_speeds(o.coco17, P, fps, vel_hat, R_w2c, t_w2c, config.speed_frame, sigma=sg)
    if vel_hat is not None and config.speed_source == "cues+motion":
        speed = torch.minimum(speed, contact_speeds(o.coco17, P, fps, sigma=sg))
    p0 = stationary_probability(speed, config.xi_v)
    p0d = p0
    feet = list(FEET_IDX)
    if config.foot_xi_v is not None:
        p0[:, feet] = stationary_probability(speed[:, feet], config.foot_xi_v)
    if config.depth_xi_v is not None:  # the depth lock's own ξ for the feet (it costs no reprojection)
        p0d = p0.clone()
        p0d[:, feet] = stationary_probability(speed[:, feet], config.depth_xi_v)
    # saturating lock p_s = clamp(g (1 − v/ξ_v), 0, 1): the feet take lock_gain (across the ray)
    # and depth_gain (along it), the wrists hand_gain
    dg = config.lock_gain if config.depth_gain is None else config.depth_gain
    g_lat = torch.tensor(
        [config.lock_gain] * 2 + [config.hand_gain] * 2 + [config.lock_gain] * 4, dtype=p0.dtype, device=p0.device
    )
    g_dep = torch.tensor([dg] * 2 + [config.hand_gain] * 2 + [dg] * 4, dtype=p0.dtype, device=p0.device)
    p = p0 if bool((g_lat == 1.0).all()) else (g_lat * p0).clamp(max=1.0)
    if p0d is not p0:
        pd = (g_dep * p0d).clamp(max=1.0)
    else:
        pd = p if bool((g_dep == g_lat).all()) else (g_dep * p0).clamp(max=1.0)
    for q in (p, pd) if pd is not p else (p,):
        if not config.hands:
            q[:, 2:4] = 0.0
        if not config.ankles:
            q[:, 0:2] = 0.0
    return P, speed, p, pd


def _ground_contacts(P_np: np.ndarray, p, pd, fps: float, config: PostprocConfig):
    """Contacts from the ground (``ground_contact_speed``): (p, pd, p_np, the resolved ground or None)."""
    p_np = p.cpu().double().numpy()
    if config.ground_contact_speed is None or config.ground is None:
        return p, pd, p_np, None
    from .ground import ground_contact, resolve_ground

    resolved = resolve_ground(config.ground, P_np[:, 4:8], p_np[:, 4:8], fps)
    if resolved[0] is not None and resolved[1]["used"]:
        pg = torch.as_tensor(
            ground_contact(
                P_np, fps, resolved[0], config.ground_contact_speed, config.ground_contact_height, config.lock_gain
            ),
            dtype=p.dtype,
            device=p.device,
        )
        if not config.ankles:
            pg[:, 0:2] = 0.0
        if config.ground_contact_depth_only:
            pd = torch.maximum(pd if pd is not p else p.clone(), pg)
        else:
            same = pd is p
            p = torch.maximum(p, pg)
            pd = p if same else torch.maximum(pd, pg)
        p_np = p.cpu().double().numpy()
    return p, pd, p_np, resolved


def _lock_targets(
    P, P_np: np.ndarray, p, pd, p_np: np.ndarray, speed, fps: float, R_w2c, t_w2c, config: PostprocConfig
):
    """The contact lock's targets (T,8,3) and the weights the IK pins them with: (p, p_np, targets)."""
    if config.lock == "run":
        runs = contact_runs(speed.cpu().double().numpy(), config.xi_v, config.run_enter, config.run_min_frames)
        if not config.hands:
            runs[:, 2:4] = False
        if not config.ankles:
            runs[:, 0:2] = False
        tg, w_run = run_targets(P_np, runs, config.run_blend, config.run_strength)
        p_np = np.maximum(w_run, 0.0)  # the lock's weight: what the IK pins and what sliding() weighs
        p = torch.as_tensor(p_np, dtype=P.dtype, device=P.device)
        return p, p_np, torch.as_tensor(tg, dtype=P.dtype, device=P.device)
    if config.lock == "recursive":
        from .ground import blended_lock

        acc = getattr(config, "release_accel", None)  # a rejected opt-in (postproc_trials.PostprocTrials)
        tg = blended_lock(P_np, p_np, fps, config.release_speed, accel=acc)
        if pd is not p:
            pd_np = pd.cpu().double().numpy()
            Cw = camera_centres(R_w2c.detach().cpu().double().numpy(), t_w2c.detach().cpu().double().numpy())
            depth = blended_lock(P_np, pd_np, fps, config.release_speed, config.depth_hold_max, acc)
            tg = split_targets(P_np, tg, depth, Cw)
            p_np = np.maximum(p_np, pd_np)
            p = torch.as_tensor(p_np, dtype=P.dtype, device=P.device)
        return p, p_np, torch.as_tensor(tg, dtype=P.dtype, device=P.device)
    raise ValueError(f"contact lock must be 'recursive' or 'run', got {config.lock!r}")


def _ik_head(body, params: dict, betas, targets, p, config: PostprocConfig, X_ref, frames: Optional[int], ftol):
    """:func:`contact_ik` on the first ``frames`` frames (all: None); the later frames keep ``params``.

    The head's last frames see no future beyond it (E_smooth's stencil ends there): a stream window
    (:mod:`.streaming`) asks for the frames it emits plus a margin, and solves the rest again next time."""
    T = targets.shape[0]
    if frames is None or not 4 <= frames < T:
        return contact_ik(body, params, betas, targets, p, config, X_ref=X_ref, ftol=ftol)
    if betas is not None and betas.dim() == 2 and betas.shape[0] == T:  # per-frame shape: its head
        betas = betas[:frames]
    head, stats = contact_ik(body, {k: v[:frames] for k, v in params.items()}, betas, targets[:frames], p[:frames],
                             config, X_ref=X_ref[:frames], ftol=ftol)
    stats["ik_frames"] = int(frames)
    return {k: torch.cat((head[k], params[k][frames:].detach())) for k in head}, stats


def postprocess(
    body,
    params: dict,
    betas,
    fps: float,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    vel_hat: Optional[torch.Tensor] = None,
    config: PostprocConfig = PostprocConfig(),
    ik_frames: Optional[int] = None,
    ik_ftol: Optional[float] = None,
) -> tuple[dict, dict]:
    """Contact lock + IK on refined parameters; returns (new params, contact stats).

    ik_frames / ik_ftol: a stream window's (:class:`~htd_refine.optim.config.StreamingConfig`): the lock runs on
    every frame, the IK on the first ``ik_frames`` only (:func:`_ik_head`)."""
    with torch.no_grad():
        o = body(params["global_orient"], params["body_pose"], params["transl"], betas)
        P, speed, p, pd = _lock_weights(o, fps, R_w2c, t_w2c, vel_hat, config)
    P_np = P.cpu().double().numpy()
    p, pd, p_np, resolved = _ground_contacts(P_np, p, pd, fps, config)
    p, p_np, targets = _lock_targets(P, P_np, p, pd, p_np, speed, fps, R_w2c, t_w2c, config)
    ground_stats = _apply_ground(P_np, p_np, targets, fps, config, resolved)
    if ground_stats.get("used"):
        tg = ground_stats.pop("_targets")
        changed = (np.abs(tg - P_np) > 1e-7).any(-1) & (p_np <= 0)  # the IK pins a point only where it is a contact
        p_np = np.where(changed, 1e-3, p_np)
        p = torch.as_tensor(p_np, dtype=P.dtype, device=P.device)
        targets = torch.as_tensor(tg, dtype=P.dtype, device=P.device)
    stats = {
        "contact_points": list(CONTACT_NAMES),
        "speed_source": config.speed_source if vel_hat is not None else "refined motion",
        "speed_frame": config.speed_frame if vel_hat is not None else "world",
        "contact_frames": (p_np > 0.5).sum(0).astype(int).tolist(),
        "sliding_before_m": sliding(P_np, p_np).tolist(),
        "ground": ground_stats,
    }
    if not (p_np > 0).any() or config.iters <= 0:
        stats.update(sliding_after_m=stats["sliding_before_m"], ik_iters=0)
        return {k: v.detach() for k, v in params.items()}, stats
    new, ik_stats = _ik_head(body, params, betas, targets, p, config, torch.cat((o.joints, o.coco17), 1), ik_frames,
                             ik_ftol)
    with torch.no_grad():
        o2 = body(new["global_orient"], new["body_pose"], new["transl"], betas)
        P2 = contact_points(o2).cpu().double().numpy()
        moved = (torch.cat((o2.joints, o2.coco17), 1) - torch.cat((o.joints, o.coco17), 1)).norm(dim=-1)
    stats.update(ik_stats)
    stats.update(
        sliding_after_m=sliding(P2, p_np).tolist(),
        mean_joint_change_m=float(moved.mean()),
        max_joint_change_m=float(moved.max()),
    )
    return new, stats
