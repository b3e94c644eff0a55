"""The HTD-Refine optimizer (paper Sec. 3.3 and supp. D).

Adam over the world-space pose θ (``body_pose``), root orientation Γ_w (``global_orient``)
and root translation τ_w (``transl``) of all frames jointly, shape fixed, minimising
:func:`htd_refine.optim.energy.total_energy`. Schedule (supp. D): learning rate 1e-3, linear
warm-up over the first 10 iterations, ×0.1 at iteration 1,000 of 1,500. With another
``iters`` the decay comes at ``round(2/3 · iters)`` unless ``decay_at`` is given.
``solver="lm"`` minimises the same energy to convergence instead (banded Gauss–Newton /
Levenberg–Marquardt, :mod:`htd_refine.optim.solver_lm`).

Before the optimisation the world layout is rescaled so that induced camera-space speeds
match the velocity cues (:mod:`htd_refine.optim.scale`); after it, stationary feet and hands
are pinned by a contact lock and an IK step (:mod:`htd_refine.optim.postproc`).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass, field
from typing import Optional, Union

import numpy as np
import torch

from ..core.progress import Progress
from ..cues.cues import Cues
from ..sequence import MotionSequence
from .energy import JERK_POINT_SETS, TERMS, CueTensors, EnergyWeights, jerk_points, total_energy
from .postproc import PostprocConfig, postprocess
from .camera import apply_camera_policy, camera_refine_decision
from .scale import ScaleResult, apply_scale, estimate_scale
from .solver_lm import LMSettings, Problem, as_float64_body, lm_solve

PARAMS = ("body_pose", "global_orient", "transl")
SOLVERS = ("adam", "lm")


@dataclass
class RefineConfig:
    """Optimizer settings; defaults are the paper's.

    ``use_vel`` / ``use_acc`` / ``use_kp2d`` switch energy terms off for the Table 4
    ablations (w/o vel, w/o acc, w/o vel & acc = both off); ``postproc=False`` is "w/o
    post-proc". Scale calibration runs whenever velocity cues exist and
    ``scale_calibration`` is on (it is pre-processing, not an energy term).
    ``device`` / ``dtype``: where and in what precision the parameters live (None = the
    body's); the body is moved there (``nn.Module.to``, in place).
    """

    #: "lm" (default): banded Gauss–Newton / Levenberg–Marquardt run to convergence
    #: (:mod:`.solver_lm`, settings in ``lm``): the same energy, ends ≈ 0.4 % below Adam-1500's and
    #: no benchmark metric worse beyond seed noise (docs/benchmark.md), 15–20× faster.
    #: "adam": the paper's schedule (``iters``, ``lr``, ``warmup``, ``decay_at``), unchanged (the
    #: faithful mode). ``iters=0`` switches the optimisation off with either solver.
    solver: str = "lm"
    lm: LMSettings = field(default_factory=LMSettings)
    iters: int = 1500
    lr: float = 1e-3
    warmup: int = 10
    decay_at: Optional[int] = None  # None: round(2/3 · iters), i.e. 1000 of 1500
    decay: float = 0.1
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    #: Points E_jerk smooths (:data:`~htd_refine.optim.energy.JERK_POINT_SETS`): "all" = every
    #: skeleton joint + the 4 foot points (default), "all+coco17", or "coco17" (cue joints only).
    jerk_points: str = "all"
    use_vel: bool = True
    use_acc: bool = True
    use_kp2d: bool = True
    postproc: bool = True
    postproc_config: PostprocConfig = field(default_factory=PostprocConfig)
    scale_calibration: bool = True
    #: Camera low-pass before refinement: "auto" (default) smooths only a camera recovered from
    #: the HMR's roots (``meta['camera'] == "from roots"``, σ = 3 frames) and leaves a given one
    #: untouched; a number forces that Gaussian σ in frames, 0 = off. See :mod:`htd_refine.optim.camera`.
    camera_smoothing: Union[str, float] = "auto"
    #: Joint camera refinement (:mod:`htd_refine.optim.camera`, "Joint camera refinement"):
    #: "auto" (default) refines per-frame camera translations ε_t together with the body only
    #: for a camera recovered from the HMR's roots; "off" never; "on" for any camera. A given
    #: camera under "auto" comes back bit-identical.
    camera_refine: str = "auto"
    #: λ of the camera-correction prior ``λ/T Σ_t ‖ε_t‖²`` (m²; E_reg's λ is 1e4).
    camera_refine_weight: float = 1e4
    #: λ of ε's depth component (along camera z); None = ``camera_refine_weight``
    camera_refine_depth_weight: Optional[float] = None
    #: a recovered camera whose centre stays within this distance (m) of its mean is a tripod: no
    #: hand shake to recover, so it is not refined (ε there only trades the init's own noise:
    #: TRAM-like static/roots benchmark cell FS 9.5 → 10.4 mm with it, docs/benchmark.md)
    camera_refine_min_travel_m: float = 0.02
    scale_mode: str = "layout"
    #: Robust start (:mod:`.robust_start`): "auto" (default) moves the init onto its keypoints in camera
    #: space when it projects more than ``START_GATE`` of the box height from them, then approaches the
    #: optimum through a Geman–McClure E_K (LM); "on" always does both; "off" never. A start within the gate
    #: is left bit for bit as it was.
    robust_start: str = "auto"
    #: Result guard (:mod:`.guard`): compare the result with the input on what the input can judge; retry
    #: with the robust settings, else fall back to the input, and say so (``RefineResult.guard``). False: off.
    guard: bool = True
    #: the keypoint-size scale's guard (:func:`~htd_refine.optim.scale.guard_keypoint_scale`); False = the gate before issue 25
    scale_guard: bool = True
    device: Optional[Union[str, torch.device]] = None
    dtype: Optional[torch.dtype] = None  # None: the body's dtype (float32 for the shipped bodies)
    progress: bool = True
    log_every: int = 25
    #: Streaming (:mod:`.streaming`): the first ``fixed_frames`` frames are held exactly at the
    #: sequence's values (context for E_V/E_A/E_jerk; untouched by the solver and the contact IK). 0 = none.
    fixed_frames: int = 0
    #: Optional start of the optimisation (warm start): ``{"body_pose", "global_orient", "transl"}``
    #: arrays (T, ·); the energy's prior stays on the sequence. None = start at the sequence.
    warm_start: Optional[dict] = None

    def decay_iteration(self) -> int:
        return self.decay_at if self.decay_at is not None else round(2 * self.iters / 3)

    def lr_at(self, it: int) -> float:
        """Learning rate of iteration ``it`` (0-based): linear warm-up, then one step decay."""
        lr = self.lr * min(1.0, (it + 1) / max(self.warmup, 1))
        return lr * self.decay if it >= self.decay_iteration() else lr

    def as_dict(self) -> dict:
        d = asdict(self)
        d["device"] = None if self.device is None else str(self.device)
        d["dtype"] = str(self.dtype)
        d["warm_start"] = None if self.warm_start is None else "given"
        return d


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
    #: The result guard (:mod:`htd_refine.optim.guard`): ``status`` ("ok", "retried", "fallback_init") and the checks.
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
    # Same rule as htd_refine.body.pose_sequence, so the refined and the written joints agree.
    if seq.betas is None or not body.num_betas:
        return None
    b = torch.as_tensor(np.asarray(seq.betas), dtype=dtype, device=device).reshape(-1)
    if b.shape[0] > body.num_betas:
        warnings.warn(f"{seq.meta.get('source', 'sequence')}: {b.shape[0]} shape coefficients for a body with "
                      f"{body.num_betas}; using the body's mean shape")
        return None
    return b


def _terms_float(total: torch.Tensor, terms: dict) -> dict:
    out = {k: float(v) for k, v in terms.items()}
    out["total"] = float(total)
    return out


def _run_lm(body, betas, init, R_w2c, t_w2c, K, fps, targets, weights, config, names, dtype, evaluate, start=None,
            cam_weight: float = 0.0):
    """The "lm" solver in float64 from ``init``; returns (params in ``dtype``, history rows, info).

    ``cam_weight > 0``: the camera corrections ε (T,3) are solved too and returned as
    ``params["cam_eps"]`` (float64)."""
    f64 = torch.float64
    body64 = as_float64_body(body)
    c64 = CueTensors(**{k: None if v is None else v.to(f64) for k, v in vars(targets).items()})
    T = init["body_pose"].shape[0]
    extra = [torch.zeros(T, 3, dtype=f64, device=init["transl"].device)] if cam_weight > 0 else []
    x0 = torch.cat([init[k].to(f64) for k in PARAMS] + extra, dim=1)
    prob = Problem(body64, init["body_pose"].shape[1], None if betas is None else betas.to(f64), x0, R_w2c.to(f64),
                   t_w2c.to(f64), K.to(f64), fps, c64, weights, config.jerk_points, cam_weight=float(cam_weight),
                   cam_weight_depth=None if config.camera_refine_depth_weight is None or not cam_weight
                   else float(config.camera_refine_depth_weight))
    prob.fixed_frames = int(config.fixed_frames)
    if start is not None:
        prob.x_start = torch.cat([start[k].detach().to(f64) for k in PARAMS] + extra, dim=1)
    rows: list[torch.Tensor] = []

    def record(x):
        total, terms = prob.energy(x)
        rows.append(torch.stack([total.detach()] + [terms[k].detach() for k in names]))

    with torch.no_grad():
        record(x0)
        x, info = lm_solve(prob, config.lm, progress=config.progress, on_accept=record)
    xg = x.clone().requires_grad_(True)
    prob.energy(xg)[0].backward()  # the final gradient, for the report
    h = info.pop("history")
    info["grad_max"] = [r["grad_max"] for r in h] + [float(xg.grad.abs().max())]
    info["lambda"] = [None] + [r["mu"] for r in h]
    info["seconds"] = [0.0] + [r["seconds"] for r in h]
    info["rejected_steps"] = sum(r["rejected"] for r in h)
    info["name"] = "lm"
    info["settings"] = config.lm.as_dict()
    params = {k: v.detach().to(dtype) for k, v in prob.split(x).items()}
    if cam_weight > 0:
        params["cam_eps"] = prob.camera_correction(x).detach().clone()
    return params, rows, info


def refine(seq: MotionSequence, body, cues: Optional[Cues] = None, config: Optional[RefineConfig] = None) -> RefineResult:
    """Refine a world-space motion with the HTD-Refine energy; see the module docstring."""
    config = config or RefineConfig()
    cues = cues if cues is not None else Cues(fps=seq.fps)
    t_start = time.perf_counter()
    T, fps = seq.num_frames, float(seq.fps)
    cues.check_against(T, fps, cues.meta.get("source"))
    if T < 4:
        raise ValueError(f"{seq.meta.get('source', 'sequence')}: refinement needs at least 4 frames, got {T}")
    if config.guard and config.iters > 0:  # judged against the input, retried or fallen back (optim/guard.py)
        from .guard import guarded_refine

        return guarded_refine(seq, body, cues, config)
    device = torch.device(config.device) if config.device is not None else body.device
    dtype = config.dtype or body.dtype
    body = body.to(device=device, dtype=dtype)
    betas = _betas(body, seq, device, dtype)
    timings = {}

    # --- scale calibration (pre-processing) ------------------------------------------
    scale_res = ScaleResult(mode=config.scale_mode, reason="no velocity cues" if cues.vel is None else "disabled")
    if config.scale_calibration and cues.vel is not None:
        d = seq.torch(device=device, dtype=dtype)
        with torch.no_grad():
            o = body(d["global_orient"], d["body_pose"], d["transl"], betas)
        vc = None if cues.vel_conf is None else torch.as_tensor(cues.vel_conf)
        scale_res = estimate_scale(o.coco17, o.joints[:, 0], d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), fps,
                                   vc, mode=config.scale_mode, kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, K=d["K"],
                                   guard=config.scale_guard)
        J0 = body.rest_pelvis(betas).detach().cpu().numpy()
        seq = apply_scale(seq, J0, scale_res.scale, config.scale_mode)
    timings["scale_s"] = time.perf_counter() - t_start

    # --- camera smoothing (pre-processing; after the scale, which it would bias slightly) ---
    if config.iters > 0 or config.postproc:
        seq, camera_info = apply_camera_policy(seq, config.camera_smoothing)
    else:
        camera_info = apply_camera_policy(seq, 0.0)[1]  # nothing runs: the input comes back as it is
    refine_cam, skipped = (camera_refine_decision(config.camera_refine, seq, config.camera_refine_min_travel_m)
                           if config.iters > 0 else (False, None))
    if skipped:
        camera_info["camera_refine_skipped"] = skipped
    cam_weight = float(config.camera_refine_weight) if refine_cam else 0.0
    if refine_cam and not (np.isfinite(cam_weight) and cam_weight > 0):
        raise ValueError(f"camera_refine_weight must be a positive number, got {config.camera_refine_weight!r}")
    camera_info["camera_refine"] = str(config.camera_refine)
    camera_info["camera_refined"] = bool(refine_cam)

    start_info: dict = {"applied": False, "reason": "off"}
    if (config.robust_start != "off" and config.iters > 0 and config.use_kp2d and not config.fixed_frames
            and config.warm_start is None):  # optim/robust_start.py (not in streaming windows)
        from .robust_start import align_to_keypoints, depth_deadband_for

        d = seq.torch(device=device, dtype=dtype)
        with torch.no_grad():
            o = body(d["global_orient"], d["body_pose"], d["transl"], betas)
        ddb = depth_deadband_for(scale_res.evidence)  # 0.15: a declined scale was the body's depth
        seq, start_info = align_to_keypoints(seq, o.coco17, cues, force=config.robust_start == "on" or ddb < 0.3,
                                             depth_deadband=ddb)
    d = seq.torch(device=device, dtype=dtype)
    R_w2c, t_w2c, K = d["R_w2c"], d["t_w2c"], d["K"]
    targets = CueTensors.from_cues(cues, device, dtype, config.use_kp2d, config.use_vel, config.use_acc)
    init = {k: d[k].detach().clone() for k in PARAMS}
    params = {k: d[k].detach().clone().requires_grad_(True) for k in PARAMS}
    nfix = max(0, min(int(config.fixed_frames), T))
    if config.warm_start is not None:  # start elsewhere; pinned frames still start (and stay) at the sequence
        params = {k: torch.cat((d[k][:nfix], torch.as_tensor(np.asarray(config.warm_start[k]), dtype=dtype,
                                                              device=device)[nfix:])).detach().clone().requires_grad_(True)
                  for k in PARAMS}
    weights = config.weights
    if config.jerk_points not in JERK_POINT_SETS:
        raise ValueError(f"jerk_points must be one of {JERK_POINT_SETS}, got {config.jerk_points!r}")
    if config.solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {config.solver!r}")

    def evaluate(p):
        o = body(p["global_orient"], p["body_pose"], p["transl"], betas)
        return total_energy(o.coco17, p, init, R_w2c, t_w2c, K, fps, targets, weights,
                            jerk_world=jerk_points(o, config.jerk_points))

    with torch.no_grad():
        total0, terms0 = evaluate(params)
    initial = _terms_float(total0, terms0)
    names = [k for k in TERMS if k in terms0]

    # --- optimisation ------------------------------------------------------------------
    t_opt = time.perf_counter()
    hist: list[torch.Tensor] = []
    solver_info: dict = {}
    cam_eps = None  # joint camera refinement: per-frame translation corrections (T,3), camera frame
    if config.iters > 0 and config.solver == "lm":
        lm_start = params if config.warm_start is not None else None
        if targets.kp2d is not None and (start_info.get("applied") or config.robust_start == "on"):
            lm_start, start_info["gm_rounds"] = _gm_start(body, betas, init, R_w2c, t_w2c, K, fps, targets, weights,
                                                          config, names, dtype, evaluate, lm_start, cam_weight)
        params, hist, solver_info = _run_lm(body, betas, init, R_w2c, t_w2c, K, fps, targets, weights, config, names,
                                            dtype, evaluate, start=lm_start, cam_weight=cam_weight)
        cam_eps = params.pop("cam_eps", None)
    elif config.iters > 0:
        cam_p = [torch.zeros(T, 3, dtype=dtype, device=device, requires_grad=True)] if refine_cam else []
        wz = cam_weight if config.camera_refine_depth_weight is None else float(config.camera_refine_depth_weight)
        cam_w = torch.tensor([cam_weight, cam_weight, wz], dtype=dtype, device=device)
        t_base = t_w2c

        def evaluate_adam(p):
            if not cam_p:
                return evaluate(p)
            nonlocal t_w2c
            t_w2c = t_base + cam_p[0]
            try:
                total, terms = evaluate(p)
            finally:
                t_w2c = t_base
            terms = {**terms, "cam": cam_p[0].square().sum() / T}
            return total + (cam_w * cam_p[0].square()).sum() / T, terms

        opt = torch.optim.Adam([params[k] for k in PARAMS] + cam_p, lr=config.lr_at(0))
        bar = Progress(config.progress, config.iters, f"refine (adam) {T} frames")
        for it in range(config.iters):
            lr = config.lr_at(it)
            for g in opt.param_groups:
                g["lr"] = lr
            opt.zero_grad(set_to_none=True)
            total, terms = evaluate_adam(params)
            total.backward()
            if nfix:  # zero gradient from the start: Adam never moves the pinned frames
                for k in PARAMS:
                    params[k].grad[:nfix] = 0
                for c in cam_p:
                    c.grad[:nfix] = 0
            opt.step()
            hist.append(torch.stack([total.detach()] + [terms[k].detach() for k in names]))
            bar.update(it, lambda: {k: float(v) for k, v in zip(["E"] + names, hist[-1])},
                       refresh=it % config.log_every == 0 or it == config.iters - 1)
        bar.close()
        if cam_p:
            cam_eps = cam_p[0].detach()
    if cam_eps is not None:  # the refined camera is the one the output carries (and post-processing sees)
        cam_eps = cam_eps.to(device=device, dtype=torch.float64)
        if nfix:
            cam_eps[:nfix] = 0
        t_w2c = (t_w2c.to(torch.float64) + cam_eps).to(dtype)
        camera_info["camera_correction_rms_mm"] = float(cam_eps.square().sum(-1).mean().sqrt()) * 1000.0
        camera_info["camera_correction_max_mm"] = float(cam_eps.norm(dim=-1).max()) * 1000.0
    timings["optim_s"] = time.perf_counter() - t_opt
    with torch.no_grad():
        total1, terms1 = evaluate(params)
    final_before = _terms_float(total1, terms1)
    H = torch.stack(hist).cpu().numpy() if hist else np.zeros((0, len(names) + 1))
    history = {k: H[:, i].tolist() for i, k in enumerate(["total"] + names)}

    # --- post-processing ---------------------------------------------------------------
    contact: dict = {}
    t_pp = time.perf_counter()
    if config.postproc:
        vel_hat = None if cues.vel is None else torch.as_tensor(cues.vel, dtype=dtype, device=device)
        ppc = config.postproc_config
        if nfix:
            from dataclasses import replace as _replace

            ppc = _replace(ppc, fixed_frames=nfix)
        if ppc.optimizer == "auto":  # the IK solver follows the refinement's: GN with "lm", L-BFGS with Adam
            from dataclasses import replace as _replace_opt

            ppc = _replace_opt(ppc, optimizer="gn" if config.solver == "lm" else "lbfgs")
        new, contact = postprocess(body, {k: v.detach() for k, v in params.items()}, betas, fps, R_w2c, t_w2c,
                                   vel_hat, ppc)
        params = new
        with torch.no_grad():
            total2, terms2 = evaluate(params)
        final = _terms_float(total2, terms2)
    else:
        final = final_before
    timings["postproc_s"] = time.perf_counter() - t_pp

    if nfix:  # exactly the given values (no float64 round trip)
        params = {k: torch.cat((d[k][:nfix], params[k].detach()[nfix:])) for k in PARAMS}
    if config.iters > 0 or config.postproc:
        changes = {k: params[k].detach().cpu().numpy().astype(getattr(seq, k).dtype) for k in PARAMS}
        if cam_eps is not None:
            changes["t_w2c"] = (np.asarray(seq.t_w2c, np.float64) + cam_eps.cpu().numpy()).astype(seq.t_w2c.dtype)
        out = seq.replace(**changes)
    else:
        out = seq  # nothing to do: hand back the (calibrated) input exactly
    wall = time.perf_counter() - t_start
    out = out.replace(meta={**seq.meta, "refined": {
        "solver": config.solver, "iters": solver_info.get("iters", config.iters), "scale": scale_res.scale, "postproc": config.postproc,
        "terms": names, "energy_final": final, "camera": camera_info,
    }})
    if solver_info:  # LM: per-iteration gradient norm, damping, time; iterations done
        history.update({k: solver_info.pop(k) for k in ("grad_max", "lambda", "seconds")})
    return RefineResult(
        sequence=out, history=history, final=final, initial=initial, final_before_postproc=final_before,
        wall_time_s=wall, scale=scale_res.scale, iters=solver_info.get("iters", config.iters), solver=solver_info, scale_info=scale_res.as_dict(), camera=camera_info,
        contact=contact, config=config.as_dict(), timings_s=timings, start=start_info,
    )


def _gm_start(body, betas, init, R_w2c, t_w2c, K, fps, targets, weights, config, names, dtype, evaluate, start, cam_weight):
    """The robust approach (:func:`~htd_refine.optim.robust_start.gm_start`) with the LM solver: a start for the final solve."""
    from dataclasses import replace as _rep

    from ..conventions import project, world_to_camera
    from .energy import REF_FOCAL_PX
    from .robust_start import gm_start

    Kt = K.expand(init["transl"].shape[0], 3, 3) if K.dim() == 2 else K
    scale = REF_FOCAL_PX / (0.5 * (Kt[:, 0, 0] + Kt[:, 1, 1]))

    def project_params(p):
        p = init if p is None else p
        with torch.no_grad():
            o = body(p["global_orient"], p["body_pose"], p["transl"], betas)
            return project(world_to_camera(o.coco17, R_w2c, t_w2c), K), scale

    def run_lm(t2, st, max_iters):
        cfg = _rep(config, lm=_rep(config.lm, max_iters=max_iters), progress=False)
        p, _, _ = _run_lm(body, betas, init, R_w2c, t_w2c, K, fps, t2, weights, cfg, names, dtype, evaluate, start=st,
                          cam_weight=cam_weight)
        return {k: p[k] for k in PARAMS}

    return gm_start(run_lm, targets, project_params)
