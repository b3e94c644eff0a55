"""Pre-processing of :func:`~htd_refine.optim.refine.refine`, and what its stages share.

In order: the world-scale calibration (:mod:`.scale`), the camera policy (smoothing and the decision on
joint camera refinement, :mod:`.camera`; after the scale, which smoothing would bias slightly), the
robust start (:mod:`.robust_start`), then the tensors of the energy (:class:`Stage`), which the Adam
loop (:mod:`.adam`), the LM loop (:mod:`.refine_lm`) and the post-processing read.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import torch

from ..cues.cues import Cues
from ..sequence import MotionSequence
from .camera import apply_camera_policy, camera_refine_decision
from .config import SOLVERS, RefineConfig
from .energy import JERK_POINT_SETS, TERMS, CueTensors, jerk_points, total_energy
from .scale import ScaleResult, apply_scale, estimate_scale

#: the optimised parameters, in the order of the solvers' flat x (T, n)
PARAMS = ("body_pose", "global_orient", "transl")


@dataclass
class Stage:
    """The pre-processed problem of one :func:`refine` call: the sequence after the scale, the camera policy
    and the robust start, and the energy's tensors on ``device`` in ``dtype``.

    ``t_w2c`` is the camera the energy sees; after a joint camera refinement, the refined one.
    ``params``: where the optimisation starts (leaf tensors with gradients; a warm start's values past the
    pinned frames); ``init``: the sequence's values, which E_reg keeps the motion near.
    """

    seq: MotionSequence
    body: object
    betas: Optional[torch.Tensor]
    config: RefineConfig
    device: torch.device
    dtype: torch.dtype
    fps: float
    d: dict  # seq.torch(device, dtype)
    R_w2c: torch.Tensor
    t_w2c: torch.Tensor
    K: torch.Tensor
    targets: CueTensors
    init: dict
    params: dict
    nfix: int  # pinned frames (streaming), clamped to [0, T]
    refine_cam: bool
    cam_weight: float
    scale_res: ScaleResult
    camera_info: dict
    start_info: dict
    timings: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)  # term values at ``params`` (floats, plus "total")
    names: list = field(default_factory=list)  # the energy's terms, in TERMS order

    @property
    def T(self) -> int:
        return self.seq.num_frames

    def evaluate(self, p: dict, t_w2c: Optional[torch.Tensor] = None):
        """(total, terms) of the energy at parameters p; ``t_w2c`` None = the stage's camera."""
        o = self.body(p["global_orient"], p["body_pose"], p["transl"], self.betas)
        e = self.config.energy
        return total_energy(o.coco17, p, self.init, self.R_w2c, self.t_w2c if t_w2c is None else t_w2c, self.K,
                            self.fps, self.targets, e.weights, jerk_world=jerk_points(o, e.jerk_points))


def terms_float(total: torch.Tensor, terms: dict) -> dict:
    out = {k: float(v) for k, v in terms.items()}
    out["total"] = float(total)
    return out


def preprocess(seq: MotionSequence, body, betas, cues: Cues, config: RefineConfig, device, dtype,
               t_start: float) -> Stage:
    """Scale, camera policy, robust start, then the :class:`Stage` (with the initial energy terms)."""
    seq, scale_res = calibrate_scale(seq, body, betas, cues, config, device, dtype)
    timings = {"scale_s": time.perf_counter() - t_start}
    seq, camera_info, refine_cam, cam_weight = camera_step(seq, config)
    seq, start_info = robust_start(seq, body, betas, cues, config, scale_res, device, dtype)
    st = make_stage(seq, body, betas, cues, config, device, dtype, refine_cam=refine_cam, cam_weight=cam_weight,
                    scale_res=scale_res, camera_info=camera_info, start_info=start_info)
    st.timings = timings
    with torch.no_grad():
        total0, terms0 = st.evaluate(st.params)
    st.initial = terms_float(total0, terms0)
    st.names = [k for k in TERMS if k in terms0]
    return st


def calibrate_scale(seq: MotionSequence, body, betas, cues: Cues, config: RefineConfig, device, dtype):
    """(scaled sequence, ScaleResult): the layout scale from the velocity cues (:mod:`.scale`)."""
    sc = config.scale
    scale_res = ScaleResult(mode=sc.mode, reason="no velocity cues" if cues.vel is None else "disabled")
    if sc.calibration and cues.vel is not None:
        d = seq.torch(device=device, dtype=dtype)
        with torch.no_grad():
            o = body(d["global_orient"], d["body_pose"], d["transl"], betas)
        vc = None if cues.vel_conf is None else torch.as_tensor(cues.vel_conf)
        scale_res = estimate_scale(o.coco17, o.joints[:, 0], d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel),
                                   float(seq.fps), vc, mode=sc.mode, kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, K=d["K"],
                                   guard=sc.guard)
        if getattr(sc, "spread_z", 0.0) > 0:  # a benchmark-only trial (optim.scale_trials)
            from .scale_spread import decline_within_spread

            scale_res = decline_within_spread(scale_res, o.coco17, d, cues, float(seq.fps), sc.spread_z)
        J0 = body.rest_pelvis(betas).detach().cpu().numpy()
        seq = apply_scale(seq, J0, scale_res.scale, sc.mode)
    return seq, scale_res


def camera_step(seq: MotionSequence, config: RefineConfig):
    """(sequence, camera info, refine the camera?, camera-prior weight): the camera policy (:mod:`.camera`)."""
    cc, iters = config.camera, config.solver.iters
    if iters > 0 or config.postproc:
        seq, camera_info = apply_camera_policy(seq, cc.smoothing)
    else:
        camera_info = apply_camera_policy(seq, 0.0)[1]  # nothing runs: the input comes back as it is
    refine_cam, skipped = camera_refine_decision(cc.refine, seq, cc.min_travel_m) if iters > 0 else (False, None)
    if skipped:
        camera_info["camera_refine_skipped"] = skipped
    cam_weight = float(cc.refine_weight) if refine_cam else 0.0
    if refine_cam and not (np.isfinite(cam_weight) and cam_weight > 0):
        raise ValueError(f"camera_refine_weight must be a positive number, got {cc.refine_weight!r}")
    camera_info["camera_refine"] = str(cc.refine)
    camera_info["camera_refined"] = bool(refine_cam)
    return seq, camera_info, refine_cam, cam_weight


def robust_start(seq: MotionSequence, body, betas, cues: Cues, config: RefineConfig, scale_res: ScaleResult,
                 device, dtype):
    """(sequence, start info): the init moved onto its keypoints when far from them (:mod:`.robust_start`);
    never in a streaming window."""
    start_info: dict = {"applied": False, "reason": "off"}
    if (config.robust_start != "off" and config.solver.iters > 0 and config.energy.use_kp2d
            and not config.streaming.fixed_frames and config.streaming.warm_start is None):
        from .robust_start import align_to_keypoints, depth_deadband_for

        d = seq.torch(device=device, dtype=dtype)
        with torch.no_grad():
            o = body(d["global_orient"], d["body_pose"], d["transl"], betas)
        ddb = depth_deadband_for(scale_res.evidence)  # 0.15: a declined scale was the body's depth
        seq, start_info = align_to_keypoints(seq, o.coco17, cues, force=config.robust_start == "on" or ddb < 0.3,
                                             depth_deadband=ddb)
    return seq, start_info


def make_stage(seq: MotionSequence, body, betas, cues: Cues, config: RefineConfig, device, dtype, *,
               refine_cam: bool = False, cam_weight: float = 0.0, scale_res: Optional[ScaleResult] = None,
               camera_info: Optional[dict] = None, start_info: Optional[dict] = None) -> Stage:
    """The energy's tensors of the pre-processed sequence (and what pre-processing found); checks the jerk point
    set and the solver name."""
    T = seq.num_frames
    e = config.energy
    d = seq.torch(device=device, dtype=dtype)
    targets = CueTensors.from_cues(cues, device, dtype, e.use_kp2d, e.use_vel, e.use_acc)
    init = {k: d[k].detach().clone() for k in PARAMS}
    params = {k: d[k].detach().clone().requires_grad_(True) for k in PARAMS}
    nfix = max(0, min(int(config.streaming.fixed_frames), T))
    warm = config.streaming.warm_start
    if warm is not None:  # start elsewhere; pinned frames still start (and stay) at the sequence
        params = {k: torch.cat((d[k][:nfix], torch.as_tensor(np.asarray(warm[k]), dtype=dtype, device=device)[nfix:]))
                  .detach().clone().requires_grad_(True) for k in PARAMS}
    if e.jerk_points not in JERK_POINT_SETS:
        raise ValueError(f"jerk_points must be one of {JERK_POINT_SETS}, got {e.jerk_points!r}")
    if config.solver.method not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {config.solver.method!r}")
    return Stage(seq, body, betas, config, device, dtype, float(seq.fps), d, d["R_w2c"], d["t_w2c"], d["K"], targets,
                 init, params, nfix, refine_cam, cam_weight, scale_res or ScaleResult(mode=config.scale.mode),
                 {} if camera_info is None else camera_info, {} if start_info is None else start_info)
