"""The LM loop of :func:`~htd_refine.optim.refine.refine` (``solver.method="lm"``): the energy of a
:class:`~htd_refine.optim.preprocess.Stage` minimised to convergence by :func:`~.solver_lm.lm_solve`
in float64, after the robust approach when the start was moved onto the keypoints."""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import torch

from .body64 import as_float64_body
from .energy import CueTensors
from .lm_memo import EnergyMemo
from .preprocess import PARAMS, Stage
from .solver_lm import LMSettings, Problem, lm_solve


def solve_lm(st: Stage):
    """(params in ``st.dtype``, history rows, solver info, camera corrections ε (T,3) float64 or None)."""
    config = st.config
    lm_start = st.params if config.streaming.warm_start is not None else None
    if st.targets.kp2d is not None and (st.start_info.get("applied") or config.robust_start == "on"):
        lm_start, st.start_info["gm_rounds"] = gm_approach(st, lm_start)
    term = contact_term(st)
    from .contact_refit import wants_refit

    lm = config.solver.lm
    ftol = getattr(config.energy.contact, "lm_ftol", None)  # round 6's negative (:mod:`.contact_trials`)
    if term is not None and ftol is not None:
        lm = replace(lm, ftol=float(ftol))
    if wants_refit(term, config.energy.contact, config.postproc_config.ground):
        params, hist, solver_info = _solve_refit(st, term, lm_start, lm)
    else:
        params, hist, solver_info = run_lm(st, st.targets, lm, config.progress, lm_start)
    return params, hist, solver_info, params.pop("cam_eps", None)


def _solve_refit(st: Stage, term, lm_start, lm: LMSettings):
    """Pass 1 without the contact term's ground, its ground refitted to pass 1's feet, pass 2 from there
    (:mod:`.contact_refit`)."""
    from .contact_refit import pass2_term, refit_term, without_ground

    config, f64 = st.config, torch.float64
    cc = config.energy.contact
    lm1 = lm if cc.pass1_iters is None else replace(lm, max_iters=int(cc.pass1_iters))
    p1, _, info1 = run_lm(st, st.targets, lm1, False, lm_start, contact=without_ground(term))
    tilt = getattr(cc, "refit_tilt_deg", None)  # this and refit_max_rms: round 7's negatives (:mod:`.contact_trials`)
    tilt = cc.ground_tilt_deg if tilt is None else tilt
    term2, refit = refit_term(term, as_float64_body(st.body), p1, st.betas, st.fps, tilt, cc.refit_tilt_clamp_deg)
    term2, refit["ground_dropped"] = pass2_term(term2, refit, getattr(cc, "refit_max_rms", None))
    start = {k: v.to(f64) for k, v in p1.items()}
    lm2 = lm
    if config.energy.contact.refit_iters is not None:
        lm2 = replace(lm2, max_iters=int(config.energy.contact.refit_iters))
    params, hist, info = run_lm(st, st.targets, lm2, config.progress, start, contact=term2)
    info["contact_refit"] = {**refit, "pass1_iters": info1.get("iters"), "pass2_iters": info.get("iters")}
    return params, hist, info


def run_lm(st: Stage, targets: CueTensors, lm: LMSettings, progress: bool, start: Optional[dict] = None,
           contact=False):
    """The "lm" solver in float64 from ``st.init`` (or ``start``); returns (params in ``st.dtype``, history
    rows, info).

    With ``st.cam_weight > 0`` the camera corrections ε (T,3) are solved too and returned as
    ``params["cam_eps"]`` (float64). ``contact``: the contact term to use instead of the stage's (False: the
    stage's, :func:`contact_term`)."""
    f64 = torch.float64
    init, cam_weight, config = st.init, st.cam_weight, st.config
    c64 = CueTensors(**{k: None if v is None else v.to(f64) for k, v in vars(targets).items()})
    T = init["body_pose"].shape[0]
    extra = [torch.zeros(T, 3, dtype=f64, device=init["transl"].device)] if cam_weight > 0 else []
    x_init = torch.cat([init[k].to(f64) for k in PARAMS] + extra, dim=1)
    x0, start = _reg_centre(st, x_init, extra, start)
    depth_w = config.camera.refine_depth_weight
    prob = Problem(as_float64_body(st.body), init["body_pose"].shape[1], None if st.betas is None else st.betas.to(f64),
                   x0, st.R_w2c.to(f64), st.t_w2c.to(f64), st.K.to(f64), st.fps, c64, config.energy.weights,
                   config.energy.jerk_points, cam_weight=float(cam_weight),
                   cam_weight_depth=None if depth_w is None or not cam_weight else float(depth_w))
    prob.fixed_frames = int(config.streaming.fixed_frames)
    if getattr(config.energy.contact, "reg_adapt", None):  # round 11's second trial (:func:`.reg_target.reg_scale`)
        _adapt_reg(st, prob, x_init)
    prob.contact = contact_term(st) if contact is False else contact
    if start is not None:
        eps = [start["cam_eps"].detach().to(f64)] if extra and "cam_eps" in start else extra
        prob.x_start = torch.cat([start[k].detach().to(f64) for k in PARAMS] + eps, dim=1)
    rows: list[torch.Tensor] = []
    memo = EnergyMemo(prob, lm.chord_steps > 0)  # the accepted points' forward passes, reused (bit-identical)

    def record(out):
        total, terms = out
        rows.append(torch.stack([total.detach()] + [terms[k].detach() for k in st.names]))

    with torch.no_grad():
        record(prob.energy(x_init))
        x, info = lm_solve(prob, lm, progress=progress, on_accept=lambda z: record(memo.terms(z)), memo=memo)
    g_final = memo.grad(x)  # the final gradient, for the report
    memo.forget()
    h = info.pop("history")
    info["grad_max"] = [r["grad_max"] for r in h] + [float(g_final.abs().max())]
    info["lambda"] = [None] + [r["mu"] for r in h]
    info["seconds"] = [0.0] + [r["seconds"] for r in h]
    info["rejected_steps"] = sum(r["rejected"] for r in h)
    info["name"] = "lm"
    if prob.contact is not None:
        info["contact_energy"] = prob.contact.info
    info["settings"] = lm.as_dict()
    params = {k: v.detach().to(st.dtype) for k, v in prob.split(x).items()}
    if cam_weight > 0:
        params["cam_eps"] = prob.camera_correction(x).detach().clone()
    return params, rows, info


def contact_term(st: Stage):
    """The soft contact term of the stage's init (:mod:`.energy_contact`; computed once per stage), or None."""
    cfg = st.config.energy.contact
    if not cfg.active:
        return None
    if "_contact_term" not in st.__dict__:
        from .energy_contact import make_contact_term

        f64 = torch.float64
        init = {k: v.to(f64) for k, v in st.init.items()}
        vel = None if st.targets.vel is None else st.targets.vel.to(f64)
        ground = st.config.postproc_config.ground
        st.__dict__["_contact_term"] = make_contact_term(
            as_float64_body(st.body), init, None if st.betas is None else st.betas.to(f64), st.fps,
            st.R_w2c.to(f64), st.t_w2c.to(f64), vel, cfg, ground,
            keypoints=(st.targets.kp2d, st.targets.kp2d_conf, st.K) if cfg.evidence is not None else None)
    return st.__dict__["_contact_term"]


def _adapt_reg(st: Stage, prob: Problem, x_init: torch.Tensor) -> None:
    """The benchmark-only ``ContactTrials.reg_adapt`` (issue 21, round 11): λ_reg times
    :func:`.reg_target.reg_scale`'s factor, on every column (True) or on some joints' θ only (``"pose"``, ``"legs"``,
    ``"limbs"``: Γ, τ and the other joints keep the paper's); the factor is reported in ``st.start_info``."""
    from .reg_target import LEG_JOINTS, LIMB_JOINTS, reg_scale

    k, st.start_info["reg_adapt"] = reg_scale(prob, x_init)
    mode = st.config.energy.contact.reg_adapt
    joints = {"legs": LEG_JOINTS, "limbs": LIMB_JOINTS, "pose": range(prob.D // 3)}.get(mode)
    if joints is None:
        prob.weights = replace(prob.weights, reg=prob.weights.reg * k)
    elif k < 1.0:
        cols = torch.ones(prob.n_body, dtype=x_init.dtype, device=x_init.device)
        for j in joints:
            cols[3 * j:3 * j + 3] = k
        prob.reg_cols = cols


def _reg_centre(st: Stage, x_init: torch.Tensor, extra: list, start: Optional[dict]):
    """(E_reg's centre, the start): ``x_init`` and ``start`` as given, unless the benchmark-only
    ``ContactTrials.reg_target_sigma`` (issue 21, round 11; :mod:`.reg_target`) low-passes the centre, in which
    case the solve starts at the init itself (where no other start is given)."""
    sigma = getattr(st.config.energy.contact, "reg_target_sigma", None)
    if not sigma:
        return x_init, start
    from .reg_target import lowpass_target

    f64 = torch.float64
    target = lowpass_target({k: st.init[k].to(f64) for k in PARAMS}, float(sigma))
    return torch.cat([target[k] for k in PARAMS] + extra, dim=1), st.init if start is None else start


def gm_approach(st: Stage, start: Optional[dict]):
    """The robust approach (:func:`~htd_refine.optim.robust_start.gm_start`) with the LM solver: a start for
    the final solve, and its rounds."""
    from ..conventions import project, world_to_camera
    from .energy import REF_FOCAL_PX
    from .robust_start import gm_start

    init, K = st.init, st.K
    Kt = K.expand(init["transl"].shape[0], 3, 3) if K.dim() == 2 else K
    scale = REF_FOCAL_PX / (0.5 * (Kt[:, 0, 0] + Kt[:, 1, 1]))

    def project_params(p):
        p = init if p is None else p
        with torch.no_grad():
            o = st.body(p["global_orient"], p["body_pose"], p["transl"], st.betas)
            return project(world_to_camera(o.coco17, st.R_w2c, st.t_w2c), K), scale

    def run(t2, s, max_iters):
        p, _, _ = run_lm(st, t2, replace(st.config.solver.lm, max_iters=max_iters), False, start=s)
        return {k: p[k] for k in PARAMS}

    return gm_start(run, st.targets, project_params)
