"""The HTD-Refine optimizer (paper Sec. 3.3 and supp. D).

Adam over the world-space pose θ (``body_pose``), root orientation Γ_w (``global_orient``)
and root translation τ_w (``transl``) of all frames jointly, shape fixed, minimising
:func:`htd_refine.optim.energy.total_energy`. Schedule (supp. D): learning rate 1e-3, linear
warm-up over the first 10 iterations, ×0.1 at iteration 1,000 of 1,500. With another
``iters`` the decay comes at ``round(2/3 · iters)`` unless ``decay_at`` is given.
``solver.method="lm"`` minimises the same energy to convergence instead (banded Gauss–Newton /
Levenberg–Marquardt, :mod:`htd_refine.optim.solver_lm`).

:func:`refine` runs the stages in order, each in a function of its own: pre-processing
(:mod:`.preprocess`: the world layout is rescaled so that induced camera-space speeds match the
velocity cues, :mod:`.scale`; the camera policy; the robust start), the optimisation (:mod:`.adam` or
:mod:`.refine_lm`), the joint camera correction, the post-processing (stationary feet and hands pinned
by a contact lock and an IK step, :mod:`.postproc`) and the result. Settings: :mod:`.config`.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
import torch

from ..cues.cues import Cues
from ..sequence import MotionSequence
from .config import (
    FLAT_FIELDS,
    SOLVERS,
    CameraConfig,
    EnergyConfig,
    RefineConfig,
    ScaleConfig,
    SolverConfig,
    StreamingConfig,
)
from .postproc import postprocess
from .preprocess import PARAMS, Stage, preprocess, terms_float

__all__ = ["FLAT_FIELDS", "PARAMS", "SOLVERS", "CameraConfig", "EnergyConfig", "RefineConfig", "RefineResult",
           "ScaleConfig", "SolverConfig", "StreamingConfig", "refine"]


@dataclass
class RefineResult:
    """What :func:`refine` returns.

    sequence: refined MotionSequence (calibrated camera ``t_w2c`` and root ``transl``).
    history: term → value at every iteration (unweighted, before that iteration's step),
        plus ``total`` (weighted). With ``solver="lm"``: entry 0 is the initialization and entry
        i the state after iteration i, plus ``grad_max`` (‖∂E/∂x‖∞ there), ``lambda`` (LM
        damping after the iteration) and ``seconds`` per iteration.
    iters: iterations done (Adam: ``config.iters``; LM: Gauss–Newton steps taken).
    initial / final: term values of the (calibrated) initialization and of the returned
        motion (after post-processing); ``final_before_postproc`` too.
    """

    sequence: MotionSequence
    history: dict
    final: dict
    initial: dict
    final_before_postproc: dict
    wall_time_s: float
    scale: float
    iters: int
    scale_info: dict = field(default_factory=dict)
    contact: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)
    #: Where the camera came from and what was done to it (:func:`~htd_refine.optim.camera.apply_camera_policy`).
    camera: dict = field(default_factory=dict)
    #: The solver's own summary ("lm": iterations, stop reason, seconds); empty for "adam".
    solver: dict = field(default_factory=dict)
    #: The robust start (:func:`~htd_refine.optim.robust_start.align_to_keypoints`): applied or not, and why.
    start: dict = field(default_factory=dict)
    #: The result guard (:mod:`htd_refine.optim.guard`): ``status`` ("ok", "uncertain", "retried", "fallback_init")
    #: and the checks.
    guard: dict = field(default_factory=dict)

    def report(self) -> dict:
        """A JSON-able summary (energies, history, scale, contacts, timings, config)."""
        return {
            "frames": self.sequence.num_frames,
            "fps": self.sequence.fps,
            "iters": self.iters,
            "wall_time_s": self.wall_time_s,
            "timings_s": self.timings_s,
            "scale": self.scale,
            "scale_info": self.scale_info,
            "energy_initial": self.initial,
            "energy_final_before_postproc": self.final_before_postproc,
            "energy_final": self.final,
            "history": self.history,
            "contact": self.contact,
            "camera": self.camera,
            "solver": self.solver,
            "start": self.start,
            "guard": self.guard,
            "config": self.config,
        }


def _betas(body, seq: MotionSequence, device, dtype):
    # The rule of htd_refine.body.pose_sequence (body.betas.betas_apply), so the refined and the written joints agree.
    from ..body.betas import betas_apply

    if seq.betas is None or not body.num_betas:
        return None
    b = torch.as_tensor(np.asarray(seq.betas), dtype=dtype, device=device).reshape(-1)
    if not betas_apply(body, b):
        warnings.warn(f"{seq.meta.get('source', 'sequence')}: {b.shape[0]} shape coefficients for a body with "
                      f"{body.num_betas}; using the body's mean shape")
        return None
    return b


def refine(
    seq: MotionSequence, body, cues: Optional[Cues] = None, config: Optional[RefineConfig] = None
) -> RefineResult:
    """Refine a world-space motion with the HTD-Refine energy; see the module docstring."""
    config = config or RefineConfig()
    cues = cues if cues is not None else Cues(fps=seq.fps)
    t_start = time.perf_counter()
    T, fps = seq.num_frames, float(seq.fps)
    cues.check_against(T, fps, cues.meta.get("source"))
    if T < 4:
        raise ValueError(f"{seq.meta.get('source', 'sequence')}: refinement needs at least 4 frames, got {T}")
    if config.guard and config.solver.iters > 0:  # judged against the input, retried or fallen back (optim/guard.py)
        from .guard import guarded_refine

        return guarded_refine(seq, body, cues, config, refine)
    device = torch.device(config.device) if config.device is not None else body.device
    dtype = config.dtype or body.dtype
    body = body.to(device=device, dtype=dtype)
    st = preprocess(seq, body, _betas(body, seq, device, dtype), cues, config, device, dtype, t_start)
    t_opt = time.perf_counter()
    params, hist, solver_info, cam_eps = optimise(st)
    if cam_eps is not None:  # the refined camera is the one the output carries (and post-processing sees)
        cam_eps = apply_camera_correction(st, cam_eps)
    st.timings["optim_s"] = time.perf_counter() - t_opt
    final_before = _terms(st, params)
    H = torch.stack(hist).cpu().numpy() if hist else np.zeros((0, len(st.names) + 1))
    history = {k: H[:, i].tolist() for i, k in enumerate(["total"] + st.names)}
    params, contact, final = postprocess_stage(st, params, cues, final_before)
    return make_result(st, params, cam_eps, history, solver_info, final_before, final, contact, t_start)


def _terms(st: Stage, params: dict) -> dict:
    """The energy's term values at ``params`` for the result (floats, plus "total"); {} in a stream window, whose
    result's energies nobody reads (``streaming.report_energies``: one body pass per evaluation saved)."""
    if not st.config.streaming.report_energies:
        return {}
    with torch.no_grad():
        total, terms = st.evaluate(params)
    return terms_float(total, terms)


def optimise(st: Stage):
    """(params, history rows, solver info, camera corrections or None): Adam or LM; nothing with ``iters=0``."""
    sc = st.config.solver
    if sc.iters > 0 and sc.method == "lm":
        from .refine_lm import solve_lm

        return solve_lm(st)
    if sc.iters > 0:
        from .adam import solve_adam

        return solve_adam(st)
    return st.params, [], {}, None


def apply_camera_correction(st: Stage, cam_eps: torch.Tensor) -> torch.Tensor:
    """Move the stage's camera by the solved ε (T,3) (zero on pinned frames); returns ε in float64."""
    cam_eps = cam_eps.to(device=st.device, dtype=torch.float64)
    if st.nfix:
        cam_eps[: st.nfix] = 0
    st.t_w2c = (st.t_w2c.to(torch.float64) + cam_eps).to(st.dtype)
    st.camera_info["camera_correction_rms_mm"] = float(cam_eps.square().sum(-1).mean().sqrt()) * 1000.0
    st.camera_info["camera_correction_max_mm"] = float(cam_eps.norm(dim=-1).max()) * 1000.0
    return cam_eps


def postprocess_stage(st: Stage, params: dict, cues: Cues, final_before: dict):
    """(params, contact stats, final term values): the contact lock and IK (:mod:`.postproc`) when on."""
    config = st.config
    contact: dict = {}
    t_pp = time.perf_counter()
    if config.postproc:
        vel_hat = None if cues.vel is None else torch.as_tensor(cues.vel, dtype=st.dtype, device=st.device)
        ppc = config.postproc_config
        if st.nfix:
            ppc = replace(ppc, fixed_frames=st.nfix)
        if ppc.optimizer == "auto":  # the IK solver follows the refinement's: GN with "lm", L-BFGS with Adam
            ppc = replace(ppc, optimizer="gn" if config.solver.method == "lm" else "lbfgs")
        params, contact = postprocess(
            st.body, {k: v.detach() for k, v in params.items()}, st.betas, st.fps, st.R_w2c, st.t_w2c, vel_hat, ppc,
            ik_frames=config.streaming.ik_frames, ik_ftol=config.streaming.ik_ftol,
        )
        final = _terms(st, params)
    else:
        final = final_before
    st.timings["postproc_s"] = time.perf_counter() - t_pp
    return params, contact, final


def make_result(
    st: Stage,
    params: dict,
    cam_eps,
    history: dict,
    solver_info: dict,
    final_before: dict,
    final: dict,
    contact: dict,
    t_start: float,
) -> RefineResult:
    """The refined sequence (pinned frames exactly as given) and its :class:`RefineResult`."""
    config, seq, nfix = st.config, st.seq, st.nfix
    iters = config.solver.iters
    if nfix:  # exactly the given values (no float64 round trip)
        params = {k: torch.cat((st.d[k][:nfix], params[k].detach()[nfix:])) for k in PARAMS}
    if iters > 0 or config.postproc:
        changes = {k: params[k].detach().cpu().numpy().astype(getattr(seq, k).dtype) for k in PARAMS}
        if cam_eps is not None:
            changes["t_w2c"] = (np.asarray(seq.t_w2c, np.float64) + cam_eps.cpu().numpy()).astype(seq.t_w2c.dtype)
        out = seq.replace(**changes)
    else:
        out = seq  # nothing to do: hand back the (calibrated) input exactly
    wall = time.perf_counter() - t_start
    out = out.replace(
        meta={
            **seq.meta,
            "refined": {
                "solver": config.solver.method,
                "iters": solver_info.get("iters", iters),
                "scale": st.scale_res.scale,
                "postproc": config.postproc,
                "terms": st.names,
                "energy_final": final,
                "camera": st.camera_info,
            },
        }
    )
    if solver_info:  # LM: per-iteration gradient norm, damping, time; iterations done
        history.update({k: solver_info.pop(k) for k in ("grad_max", "lambda", "seconds")})
    return RefineResult(
        sequence=out,
        history=history,
        final=final,
        initial=st.initial,
        final_before_postproc=final_before,
        wall_time_s=wall,
        scale=st.scale_res.scale,
        iters=solver_info.get("iters", iters),
        solver=solver_info,
        scale_info=st.scale_res.as_dict(),
        camera=st.camera_info,
        contact=contact,
        config=config.as_dict(),
        timings_s=st.timings,
        start=st.start_info,
    )
