"""A soft contact term in the LM energy (issue 21, round 3): planted foot points stay still and on the ground.

Why in the energy and not only in the post-processing: the post-processing's lock fires from speeds below
ξ_v = 0.1 m/s, and the cue's per-frame noise is of that size, so the lock misses many planted foot-frames,
which then slide at 0.2–0.4 m/s (a pop against the ground truth). Inside the energy a *soft* weight can be
wide (a foot at 0.2 m/s near the ground is still mostly "planted"), because the term competes with the cues
instead of overriding them: where the 2D keypoints really move the foot, the foot moves.

For the four foot points k (left toe, left heel, right toe, right heel) and frame t, a contact probability
``p_{t,k} ∈ [0, 1]`` is computed **once, before the solve, from the init** (:func:`contact_probability`):

* a speed factor ``S(v; v₀)`` of the foot's speed v (:func:`soft_below`: 1 below v₀/2, 0 above 1.5 v₀, a
  smoothstep between), the lower of the cue's (the ankle's velocity
  cue, camera motion removed) and the init's own world speed, low-passed as the post-processing does
  (:func:`~.contacts.contact_speeds`, σ = 1.5 frames); v₀ = ``ContactEnergyConfig.speed`` (m/s);
* times a height factor ``S(h; h₀)`` of the point's signed height above the ground fitted to the init's
  planted feet (:func:`~.ground.resolve_ground`, the post-processing's ``ground`` setting); h₀ =
  ``ContactEnergyConfig.height`` (m). Without a usable ground (a jump, a swimmer, ``--ground none``) the
  height factor is 1 and no ground term runs; nor does it (round 8b, ``ground_min_planted``) where p then plants
  almost no foot-frame and the fit scatters: a plane through a walk's slow swing moments is no floor.

The energy gains, in the LM's residual form (so the Gauss–Newton matrix stays banded: a velocity residual
couples frames t−1 and t, a ground residual one frame):

* ``E_C = w_c/(T−1) Σ_{t≥1} Σ_k m_{t,k} ρ(‖(F_k^t − F_k^{t−1})·fps‖²)``, (m/s)², ``m = min(p^{t−1}, p^t)``,
  ρ(v²) = v², Cauchy's ``σ² log(1 + v²/σ²)`` (σ = ``robust_speed``) or a dead zone ``max(0, v − v_d)²``
  (v_d = ``dead_speed``, round 4, in :meth:`ContactEnergyConfig.on`: a slow drift the keypoints carry is theirs,
  a pop is held); the Gauss–Newton matrix takes the IRLS weight ρ'(v²), which keeps it positive semi-definite and
  the gradient exact, and with the dead zone (``radial_curvature``, round 6) also the penalty's curvature along
  the velocity, ``(v_d/v) v̂v̂ᵀ``, that the IRLS weight leaves out (the LM then converges in a few steps);
* ``E_G = w_g/T Σ_t Σ_k [q_{t,k} (h − clip(h, ±d))² + min(0, h + tol)²]``, m²: planted points at the ground
  (q: the foot's larger p of toe and heel, on whichever of the two is lower, 0 on the other; beyond a dead zone
  d = 1 cm, so a clean motion's rolling contact stays as it is), and no foot point more than ``tol`` below it
  (tol = max(2 mm, 2 × the fit's rms), the post-processing's clamp floor); ``h = n·F − height`` the signed height
  above the plane.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np
import torch

from .banded import add_jt, band_products, diag_products, stencil
from .contact_evidence import soft_below


@dataclass
class ContactEnergyConfig:
    """Weights and widths of the soft contact term (module docstring). The dataclass's defaults are the term **off**
    (``weight`` and ``ground_weight`` 0; the library's ``RefineConfig`` keeps them); :meth:`on` is the tuned setting,
    opt-in (``refine`` / ``batch`` ``--contact-energy on`` with the LM solver)."""

    #: w_c, per (m/s)² of a planted foot point's world speed (E_V's weight is 1 per joint); :meth:`on`: 3000
    weight: float = 0.0
    #: w_g, per m² of a foot point's height (planted: to the ground; any: below it by more than tol); :meth:`on`: 3e5
    ground_weight: float = 0.0
    #: v₀ (m/s): the speed at which the speed factor is one half
    speed: float = 0.3
    #: h₀ (m): the height above the ground at which the height factor is one half
    height: float = 0.05
    #: the feet's velocity low-pass (frames) before their speed is taken (as the post-processing's)
    speed_sigma: float = 1.5
    #: p is eroded: the least of itself and its ``erode`` neighbours on each side (frames; 0 = off): a one-frame
    #: dip of a noisy speed is not a contact, and a contact's first and last frames, where a real foot still
    #: decelerates or already lifts, are held less
    erode: int = 1
    #: a planted point within this distance (m) of the ground is not pulled to it (the post-processing's
    #: ``ground_snap_tol``: a clean motion's rolling contact stays as it is)
    dead_zone: float = 0.01
    #: σ (m/s) of a robust (Cauchy) penalty on the planted points' speed, ``σ² log(1 + v²/σ²)`` instead of v²
    #: (None: quadratic): a slow drift is penalised in full, but a foot the cues clearly move (v ≫ σ) costs
    #: little, so a wrongly planted swing foot is not held (that cost MPJAE)
    robust_speed: Optional[float] = None
    #: share of w_c on the speed *across* the camera ray (1: isotropic); the rest of w_c is only along the ray
    #: (depth), where holding a foot costs no reprojection (the post-processing's depth lock, issue 10). Below 1 the
    #: penalty is quadratic (``robust_speed`` applies to the isotropic share only)
    lateral: float = 1.0
    #: z₀ of the keypoints' evidence (:mod:`.contact_evidence`): p times ``soft_below(z; z₀)``, z the ankle
    #: keypoint's image motion beyond a static world point's, in units of its noise (None: off)
    evidence: Optional[float] = None
    #: the evidence's low-pass σ (frames) and noise floor (px)
    evidence_sigma: float = 1.5
    evidence_noise_px: float = 0.5
    #: the evidence's noise scale: "white" (from the keypoints' second differences) or "self" (also at least the
    #: filtered residual's robust scale on the init's planted frames: a detector's error is correlated in time)
    evidence_scale: str = "white"
    #: v_d (m/s): a planted point's speed below v_d costs nothing, above it ``(v − v_d)²`` (None: ``v²``). A slow
    #: drift the keypoints carry (a heel rising over seconds, GVHMR demo 2) is left to them; a pop is still held
    dead_speed: Optional[float] = None
    #: the largest tilt (degrees) of the term's fitted ground before it falls back to a level plane (a 7° fit to a
    #: walk's few planted frames pulled its feet into a slope: docs/optimizer.md, round 4)
    ground_tilt_deg: float = 10.0
    #: onset / offset ramp (frames; 0 = off, round 5): p is eroded by ``ramp`` more frames and then averaged over
    #: ±``ramp`` frames, so the held weight rises and falls linearly over 2·ramp + 1 frames inside each contact
    #: (never above p): a foot starting to move is let go over a few frames instead of at once
    ramp: int = 0
    #: refit the term's ground to the feet of a first solve without it, then solve again from there
    #: (:mod:`.contact_refit`, round 5: the refined body need not stand on the init's plane); "auto" ground only
    ground_refit: bool = False
    #: pass 2's full LM iterations with ``ground_refit`` (None: the solver's ``max_iters``; round 6, a negative: 3
    #: matched on the dev pool but left a held-out clip 29 mm deeper in the floor; round 8, with the refit's tilt cut:
    #: 3 in :meth:`on`, held out on all 144 tasks, 2 raised one cell's jitter beyond noise, docs/optimizer.md)
    refit_iters: Optional[int] = None
    #: with ``dead_speed``: the Gauss–Newton matrix takes the dead zone's full curvature along the foot's velocity
    #: (round 6). The IRLS weight ``1 − v_d/v`` is the penalty's curvature *across* the velocity only; along it the
    #: curvature is 1, so near v_d the matrix saw almost none and the LM crept (30–100 steps against 2–3 without
    #: the term). E and its gradient are unchanged
    radial_curvature: bool = False
    #: pass 1's full LM iterations with ``ground_refit`` (None: the solver's ``max_iters``; round 7): pass 1 only
    #: places the feet for the refit, pass 2 still runs to convergence on the whole energy
    pass1_iters: Optional[int] = None
    #: the refit's tilt cut to this (degrees; None: not cut; round 7): the normal turned towards up, the height
    #: the planted feet's median along it (:func:`~.ground.clamp_tilt`)
    refit_tilt_clamp_deg: Optional[float] = None
    #: the least share of the foot-frames that p plants (a foot's larger p of toe and heel ≥ 0.5; at least
    #: ``MIN_PLANTED_FRAMES``) for the ground part to run (None: any; round 8b): on a clip where hardly a frame is
    #: planted the ground is fitted to a swing's slow moments and its below-the-ground part fights the cues
    ground_min_planted: Optional[float] = None
    #: with ``ground_min_planted``: the ground part is left out only where the fit's inliers also scatter by more
    #: than this (m; None: any rms; round 8b): a run's few planted frames still fit a floor (13–31 mm rms on the
    #: bench) whose below-the-ground part keeps its feet out of it, a walk's slow swing moments do not (45–64 mm)
    ground_sparse_rms: Optional[float] = None

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def off(cls) -> "ContactEnergyConfig":
        """The term switched off (the default: the energy before issue 21, round 3)."""
        return cls(weight=0.0, ground_weight=0.0)

    @classmethod
    def on(cls, **kw) -> "ContactEnergyConfig":
        """The tuned setting (dev-pool sweeps in docs/optimizer.md): w_c 3000, w_g 3e5 (round 3), a dead zone of
        0.1 m/s on the held speed (round 4: on GVHMR demo 2 the reprojection +9 % → +0.8 %). ``dead_speed=None``:
        round 3's. Round 5: the ground refitted to the solved feet (``ground_refit``: real GVHMR demo 1's
        reprojection +3.1 % → +0.7 %); ``ground_refit=False``: round 4's. Round 6: ``refit_iters=3`` (pass 2
        capped) matched on the dev pool but not held out (docs/optimizer.md), so pass 2 still runs to convergence;
        ``radial_curvature``: the dead zone's full curvature in the Gauss–Newton matrix (dev pool, seed 0: 5+14
        instead of 62+54 LM steps to a lower energy); ``radial_curvature=False``: round 5's. Round 7: pass 1 capped
        at 2 full LM iterations (``pass1_iters``; it only places the feet for the refit, pass 2 converges);
        ``pass1_iters=None``: round 6's. The refit's tilt cut to 3° (``refit_tilt_clamp_deg``, adopted at merge by
        the worst clip: held out on seeds 2/3 no cell worse than the term off and the one sinking clip 29.8 → 2.2 mm;
        on fresh seed 4 its worst clip's WA-MPJPE +6.8 → +0.5 mm; mixed on the dev seeds, docs/benchmark.md
        "Round 7"); ``refit_tilt_clamp_deg=None``: not cut. Round 8 (the cost): pass 1 one full iteration and pass 2
        three (``pass1_iters=1, refit_iters=3``: 1 + 3 Gauss–Newton systems instead of 2 + 4–19; the bench's refine
        1.8× → 1.4× the term off's, held out on seeds 2/3 no cell worse than the term off or round 7's beyond seed
        noise; docs/optimizer.md, round 8); ``pass1_iters=2, refit_iters=None``: round 7's. Round 8b: no ground
        part where p plants fewer than 1 % of the foot-frames (and fewer than 10) and the fit scatters by more than
        35 mm (``ground_min_planted``, ``ground_sparse_rms``: issue 22's 1,000-frame walk 1.62× → 0.94× the term
        off's CPU; fires on no bench task of seeds 0/2/3 and on 1 of 72 of fresh seed 5, docs/optimizer.md
        "Round 8b"); ``ground_min_planted=None``: round 8's. Opt-in (``--contact-energy on``); the library's
        :class:`ContactEnergyConfig` default is off."""
        return cls(**{"weight": 3000.0, "ground_weight": 3e5, "dead_speed": 0.1, "ground_refit": True,
                      "radial_curvature": True, "pass1_iters": 1, "refit_iters": 3, "refit_tilt_clamp_deg": 3.0,
                      "ground_min_planted": 0.01, "ground_sparse_rms": 0.035, **kw})

    @classmethod
    def velocity(cls, **kw) -> "ContactEnergyConfig":
        """:meth:`on` with its ground part off (``ground_weight=0``): only the planted feet's speed is held (w_c,
        the 0.1 m/s dead zone), nothing is pulled to a ground or out of it, and with no ground there is no refit
        (one solve). Round 9's lead, held out on fresh seeds 8/9 in round 10 (docs/optimizer.md, "round 10"). The
        ground fields of :meth:`on` are kept, inert, so that this is exactly the setting held out
        (``on@ground_weight=0.0`` in the benchmarks)."""
        return cls.on(**{"ground_weight": 0.0, **kw})

    @property
    def active(self) -> bool:
        return bool(self.weight) or bool(self.ground_weight)


@dataclass
class ContactTerm:
    """What the solver needs (float64, on the solver's device): p (T,4), the ground or None."""

    p: torch.Tensor
    weight: float
    ground_weight: float
    normal: Optional[torch.Tensor] = None  # (3,)
    height: float = 0.0
    tol: float = 0.002
    #: (T,2) weight of "planted at the ground" of the left / right foot: the larger p of its toe and heel
    p_foot: Optional[torch.Tensor] = None
    #: dead zone (m) of "planted at the ground": a planted point within it of the plane is left where it is
    dead_zone: float = 0.01
    robust_speed: Optional[float] = None
    lateral: float = 1.0
    dead_speed: Optional[float] = None
    #: the dead zone's curvature along the velocity in the GN matrix (:attr:`ContactEnergyConfig.radial_curvature`)
    radial: bool = False
    #: (T,4,3) unit rays from the camera centre to the init's foot points (world), when ``lateral`` < 1
    ray: Optional[torch.Tensor] = None
    info: Optional[dict] = None


def contact_probability(feet: np.ndarray, speed: np.ndarray, fps: float, ground_spec, cfg: ContactEnergyConfig):
    """(p (T,4), ground or None, info) from the init's foot points (T,4,3) m and their speeds (T,4) m/s."""
    from .ground import resolve_ground

    ps = soft_below(np.asarray(speed, np.float64), cfg.speed)
    ground, info = None, {"method": "none", "used": False}
    if ground_spec is not None and cfg.ground_weight:
        left, right = np.maximum(ps[:, 0], ps[:, 1]), np.maximum(ps[:, 2], ps[:, 3])
        per_foot = np.stack((left, left, right, right), 1)  # resolve_ground reads columns 0 and 2 (≥ 0.5: planted)
        ground, info = resolve_ground(ground_spec, feet, per_foot, fps, cfg.ground_tilt_deg)
        if info["used"] and _too_scattered(ground, ground_spec, getattr(cfg, "ground_max_rms", None)):
            info = {**info, "used": False, "why": f"fit rms {ground.rms_m:.3f} m > ground_max_rms"}
        if not info["used"]:
            ground = None
    ph = np.ones_like(ps)
    if ground is not None:
        ph = soft_below(ground.heights(feet), cfg.height)
    p = _ramp(_erode(ps * ph, cfg.erode), cfg.ramp)
    if ground is not None and isinstance(ground_spec, str) and ground_spec.lower() == "auto":  # a given one: used
        ground, info = _enough_planted(p, ground, info, cfg.ground_min_planted, cfg.ground_sparse_rms)
    return p, ground, info


#: the fewest planted foot-frames for the ground part to run with ``ground_min_planted`` (the fit's own least)
MIN_PLANTED_FRAMES = 10


def _enough_planted(p: np.ndarray, ground, info: dict, min_share: Optional[float], sparse_rms: Optional[float]):
    """(ground or None, info): the ground part left out (None) when fewer than ``min_share`` of the foot-frames
    (and fewer than :data:`MIN_PLANTED_FRAMES`) are planted by p (T,4) and the fit's rms exceeds ``sparse_rms`` (m,
    None: any); p itself is kept (why: it is the evidence that nothing stands on the plane, and its tiny weights
    keep the velocity part as cheap as the term off)."""
    if min_share is None:
        return ground, info
    pf = np.maximum(p[:, 0::2], p[:, 1::2]) >= 0.5  # (T,2): left / right foot planted
    n, least = int(pf.sum()), max(MIN_PLANTED_FRAMES, int(np.ceil(min_share * pf.size)))
    info = {**info, "planted_foot_frames": n}
    rms = ground.rms_m if np.isfinite(ground.rms_m) else 0.0
    if n >= least or (sparse_rms is not None and rms <= sparse_rms):
        return ground, info
    why = f"{n} planted foot-frames < {least} (ground_min_planted), fit rms {1000 * rms:.0f} mm"
    return None, {**info, "used": False, "why": why}


def _too_scattered(ground, spec, max_rms: Optional[float]) -> bool:
    """True when a *fitted* ground's inliers scatter beyond ``max_rms`` (m); a given ground is always used."""
    if max_rms is None or not (isinstance(spec, str) and spec.lower() == "auto"):
        return False
    return bool(np.isfinite(ground.rms_m) and ground.rms_m > max_rms)


def _erode(p: np.ndarray, k: int) -> np.ndarray:
    """The least of p over frames t−k..t+k (edges: the frames there are), per column."""
    if k <= 0 or p.shape[0] < 2:
        return p
    out = p.copy()
    for o in range(1, k + 1):
        out[o:] = np.minimum(out[o:], p[:-o])
        out[:-o] = np.minimum(out[:-o], p[o:])
    return out


def _ramp(p: np.ndarray, k: int) -> np.ndarray:
    """p eroded by k frames, then its mean over frames t−k..t+k (edges held): a linear ramp over 2k + 1 frames at
    each onset and offset, never above p."""
    if k <= 0 or p.shape[0] < 2:
        return p
    e = _erode(p, k)
    pad = np.concatenate((np.repeat(e[:1], k, 0), e, np.repeat(e[-1:], k, 0)), 0)
    c = np.concatenate((np.zeros((1,) + p.shape[1:]), np.cumsum(pad, 0)), 0)
    return np.minimum(p, (c[2 * k + 1:] - c[:-(2 * k + 1)]) / (2 * k + 1))


def make_contact_term(body, init: dict, betas, fps: float, R_w2c, t_w2c, vel_hat, cfg: ContactEnergyConfig,
                      ground_spec, dtype=torch.float64, keypoints=None) -> Optional[ContactTerm]:
    """The :class:`ContactTerm` of an init (params dict of tensors), or None when the term is off / T < 2.

    ``keypoints``: (kp2d (T,17,2) px, conf (T,17), K) for the keypoints' evidence (``cfg.evidence``), or None."""
    from ..conventions import camera_centres
    from .contacts import contact_points, contact_speeds

    T = init["transl"].shape[0]
    if not cfg.active or T < 2:
        return None
    with torch.no_grad():
        o = body(init["global_orient"], init["body_pose"], init["transl"], betas)
        P = contact_points(o)
        sp = contact_speeds(o.coco17, P, fps, sigma=cfg.speed_sigma)
        if vel_hat is not None:
            vh = vel_hat.to(o.coco17.dtype)
            sp = torch.minimum(sp, contact_speeds(o.coco17, P, fps, vh, R_w2c.to(vh.dtype), t_w2c.to(vh.dtype),
                                                  "world", sigma=cfg.speed_sigma))
    feet = o.feet.detach().cpu().double().numpy()
    p, ground, info = contact_probability(feet, sp[:, 4:8].cpu().double().numpy(), fps, ground_spec, cfg)
    if cfg.evidence is not None and keypoints is not None and keypoints[0] is not None:
        from .contact_evidence import apply_evidence

        p, ev_info = apply_evidence(p, o.coco17[:, 15:17], keypoints, R_w2c, t_w2c, cfg)
        info = {**info, **ev_info}
    dev = init["transl"].device
    term = ContactTerm(torch.as_tensor(p, dtype=dtype, device=dev), float(cfg.weight), float(cfg.ground_weight),
                       robust_speed=None if cfg.robust_speed is None else float(cfg.robust_speed),
                       lateral=float(cfg.lateral),
                       dead_speed=None if cfg.dead_speed is None else float(cfg.dead_speed),
                       radial=bool(cfg.radial_curvature))
    if term.lateral < 1.0:
        C = camera_centres(R_w2c.to(dtype), t_w2c.to(dtype))  # (T,3)
        ray = o.feet.detach().to(dtype) - C[:, None]
        term.ray = (ray / ray.norm(dim=-1, keepdim=True).clamp(min=1e-9)).to(dev)
    info = {**info, "mean_p": float(p.mean()), "planted_share": float((p >= 0.5).mean())}
    if ground is not None:
        pf = np.stack((np.maximum(p[:, 0], p[:, 1]), np.maximum(p[:, 2], p[:, 3])), 1)
        term.p_foot = torch.as_tensor(pf, dtype=dtype, device=dev)
        term.dead_zone = float(cfg.dead_zone)
        term.normal = torch.as_tensor(ground.normal, dtype=dtype, device=dev)
        term.height = float(ground.height)
        term.tol = max(0.002, 2.0 * (ground.rms_m if np.isfinite(ground.rms_m) else 0.0))
    else:
        term.ground_weight = 0.0
    term.info = info
    return term


def contact_energy(term: ContactTerm, feet: torch.Tensor, fps: float) -> tuple[torch.Tensor, dict]:
    """(weighted E_C + E_G, {"contact": E_C, "ground": E_G} unweighted) of world foot points (T,4,3)."""
    T = feet.shape[0]
    terms = {}
    total = feet.new_zeros(())
    if term.weight and T > 1:
        m = torch.minimum(term.p[1:], term.p[:-1])
        v = (feet[1:] - feet[:-1]) * fps
        lat = term.lateral
        e = m * (lat * _rho(v.square().sum(-1), term.robust_speed, term.dead_speed) if lat > 0 else 0.0)
        if term.ray is not None:
            e = e + (1.0 - lat) * m * (v * term.ray[1:]).sum(-1).square()
        terms["contact"] = e.sum() / (T - 1)
        total = total + term.weight * terms["contact"]
    if term.ground_weight and term.normal is not None:
        h = feet @ term.normal - term.height
        below = torch.clamp(h + term.tol, max=0.0)
        off = h - h.clamp(-term.dead_zone, term.dead_zone)
        terms["ground"] = (_planted(term.p_foot, h) * off * off + below * below).sum() / T
        total = total + term.ground_weight * terms["ground"]
    return total, terms


def _ray_velocity(term: ContactTerm, x, E, g, Hb, s: int, u_hi: int, P, B, fps: float, w: torch.Tensor):
    """The along-the-ray share of E_C: residual u = fps·r̂_u·(F_u − F_{u−1}) (r̂ of frame u), weight w (U,4), for the
    residuals whose first frame is s..u_hi−1; into (E, g, Hb); returns E."""
    U = u_hi - s
    r_hat = term.ray[s + 1:u_hi + 1]  # (U,4,3)
    Pf = P[:, -4:]
    res = fps * (r_hat * (Pf[1:U + 1] - Pf[:U])).sum(-1)  # (U,4)
    Ja = torch.einsum("uki,ukin->ukn", r_hat, B[:U])  # ∂(r̂·F_{u−1})
    Jb = torch.einsum("uki,ukin->ukn", r_hat, B[1:U + 1])  # ∂(r̂·F_u)
    E = E + (w * res * res).sum()
    wr = w * res
    g[s:s + U] -= fps * torch.einsum("ukn,uk->un", Ja, wr)
    g[s + 1:s + U + 1] += fps * torch.einsum("ukn,uk->un", Jb, wr)
    _directional_gn(Hb, s, U, Ja, Jb, fps, w)
    return E


def _directional_gn(Hb, s: int, U: int, Ja: torch.Tensor, Jb: torch.Tensor, fps: float, w: torch.Tensor) -> None:
    """Gauss–Newton blocks of the scalar residuals ``fps·d̂·(F_u − F_{u−1})`` (Ja, Jb (U,4,n): ∂(d̂·F) at frames
    u−1 and u), weight w (U,4), into Hb (diagonal and first off-diagonal blocks)."""
    dt = Hb.dtype
    Jaw, Jbw = (Ja * w[..., None]).to(dt), (Jb * w[..., None]).to(dt)
    f2 = fps * fps
    Hb[s:s + U, 0] += f2 * Jaw.transpose(1, 2) @ Ja.to(dt)
    Hb[s + 1:s + U + 1, 0] += f2 * Jbw.transpose(1, 2) @ Jb.to(dt)
    Hb[s:s + U, 1] -= f2 * Jaw.transpose(1, 2) @ Jb.to(dt)


def _radial_gn(Hb, s: int, u_hi: int, B, res: torch.Tensor, v2: torch.Tensor, w: torch.Tensor, dead: float,
               fps: float) -> None:
    """The dead zone's curvature along the velocity that the IRLS weight leaves out (``radial``): the Hessian of
    ``(v − v_d)²`` in v is ``(1 − v_d/v)(I − v̂v̂ᵀ) + v̂v̂ᵀ``, the IRLS matrix ``(1 − v_d/v) I``; the difference
    ``(v_d/v) v̂v̂ᵀ`` (v > v_d) is added as a directional block. res (U,12) the speeds, v2 (U,4), w (U,4) the
    term's weight; E and g are not touched."""
    U = u_hi - s
    v = v2.clamp(min=1e-30).sqrt()
    extra = w * torch.where(v > dead, dead / v, torch.zeros_like(v))
    v_hat = res.reshape(U, 4, 3) / v[..., None]
    Ja = torch.einsum("uki,ukin->ukn", v_hat, B[:U])
    Jb = torch.einsum("uki,ukin->ukn", v_hat, B[1:U + 1])
    _directional_gn(Hb, s, U, Ja, Jb, fps, extra)


def _planted(p_foot: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """(F,4) weight of "planted at the ground": each foot's weight (F,2) on whichever of its toe / heel is lower now
    (heights h (F,4); the other point of a foot may be up: a heel lifting, a toe pointing)."""
    toe_low = (h[:, 0::2] <= h[:, 1::2]).to(h.dtype)  # (F,2): left toe ≤ left heel, right toe ≤ right heel
    w = torch.stack((toe_low, 1.0 - toe_low), -1) * p_foot[..., None]  # (F,2,2)
    return w.reshape(-1, 4)


def _rho(v2: torch.Tensor, sigma: Optional[float], dead: Optional[float] = None) -> torch.Tensor:
    """Penalty of a squared speed v² ((m/s)²): v² itself, Cauchy's ``σ² log(1 + v²/σ²)``, or with a dead zone
    ``max(0, v − v_d)²`` (``dead`` = v_d; it takes precedence)."""
    if dead is not None:
        return (v2.clamp(min=1e-30).sqrt() - dead).clamp(min=0.0).square()  # 1e-30: no 0·∞ gradient at rest
    return v2 if sigma is None else sigma * sigma * torch.log1p(v2 / (sigma * sigma))


def _drho(v2: torch.Tensor, sigma: Optional[float], dead: Optional[float] = None) -> torch.Tensor:
    """dρ/d(v²): 1, ``1 / (1 + v²/σ²)``, or ``max(0, 1 − v_d/v)``."""
    if dead is not None:
        return (1.0 - dead / v2.clamp(min=1e-30).sqrt()).clamp(min=0.0)
    return torch.ones_like(v2) if sigma is None else 1.0 / (1.0 + v2 / (sigma * sigma))


def add_contact_system(term: ContactTerm, x, E, g, Hb, s: int, e: int, P, A, fps: float):
    """E_C and E_G of the chunk's residuals into (E, g, Hb) (:mod:`.solver_lm`'s layout); returns E.

    P (F,N,3), A (F,N,3,n): the chunk's points and Jacobians (frames s..s+F−1), the foot points last."""
    T, n = x.shape
    F = P.shape[0]
    B = A[:, -4:]  # (F,4,3,n)
    Y = P[:, -4:].reshape(F, 12)
    if term.weight:
        u_hi = min(e, T - 1)  # residual u = 1..T−1 on frames (u−1, u); local starts s..u_hi−1
        if u_hi > s:
            U = u_hi - s
            res = (Y[1:U + 1] - Y[:U]) * fps
            m = torch.minimum(term.p[s + 1:u_hi + 1], term.p[s:u_hi]).repeat_interleave(3, -1)
            M = x.new_zeros(F, 4, 12)
            adj = x.new_zeros(F, 12)
            v2 = res.reshape(U, 4, 3).square().sum(-1)
            wc = term.weight / (T - 1)
            if term.lateral > 0:
                wl = wc * term.lateral
                # IRLS: the weight ρ'(v²) makes Jᵀ(w r) the exact (half) gradient; JᵀWJ is the Gauss–Newton matrix
                irls = _drho(v2, term.robust_speed, term.dead_speed).repeat_interleave(3, -1)
                stencil(M, adj, 0, (-fps, fps), wl * m * irls, res)
                E = E + wl * (m[:, ::3] * _rho(v2, term.robust_speed, term.dead_speed)).sum()
                Bf = B.reshape(F, 12, n)
                band_products(Hb, s, Bf, M, 2)
                add_jt(g, s, Bf, adj)
                if term.radial and term.dead_speed is not None:
                    _radial_gn(Hb, s, u_hi, B, res, v2, wl * m[:, ::3], float(term.dead_speed), fps)
            if term.ray is not None:
                E = _ray_velocity(term, x, E, g, Hb, s, u_hi, P, B, fps, wc * (1.0 - term.lateral) * m[:, ::3])
    if term.ground_weight and term.normal is not None:
        Fk = e - s
        nrm = term.normal.to(x.dtype)
        h = P[:Fk, -4:] @ nrm - term.height  # (Fk,4)
        Bg = torch.einsum("i,tkin->tkn", nrm, B[:Fk])  # (Fk,4,n): ∂h/∂x
        pk = _planted(term.p_foot[s:e], h)
        r_b = torch.clamp(h + term.tol, max=0.0)  # below the floor
        r_p = h - h.clamp(-term.dead_zone, term.dead_zone)  # planted, beyond the dead zone
        wg = term.ground_weight / T
        E = E + wg * (pk * r_p * r_p + r_b * r_b).sum()
        add_jt(g, s, Bg, wg * (pk * r_p + r_b))
        active = pk * (r_p != 0).to(x.dtype) + (r_b < 0).to(x.dtype)
        diag_products(Hb, s, Bg, wg * active)
    return E
