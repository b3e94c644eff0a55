"""The benchmark's methods, as a table of objects (:data:`METHODS`), and what each one runs.

A :class:`BenchMethod` has a name (the key of the results), a kind (``base``: the comparison of Table 1;
``ablation``: Table 4; ``diagnostic`` and ``solver``: run only when named) and a ``run`` function from
the task's :class:`MethodContext` to a :class:`MethodOutput` (the prediction, and for a refinement its
summary). The HTD-Refine variants share one run function: a method's ``drop_cues`` (the cue fields an
ablation removes) and ``configure`` (its change to the default :class:`~htd_refine.optim.RefineConfig`)
say what differs.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

#: TRAM's trajectory filter: Gaussian σ in frames (fixed, as in TRAM; not tuned).
TRAJ_FILTER_SIGMA = 3.0
#: kinds of method that run only for ``BenchConfig.ablation_inits`` / ``ablation_scenes``
RESTRICTED_KINDS = ("ablation", "diagnostic")


@dataclass(frozen=True)
class MethodContext:
    """What every method of one (clip, scene, camera source, init) task sees."""

    body: object
    init_seq: object  # the simulated HMR output (MotionSequence)
    joints: np.ndarray  # (T,J,3) its world joints, m
    feet: np.ndarray  # (T,4,3) its world foot points, m
    fps: float
    cues: object  # the task's Cues (None when no HTD method runs)
    filter_params: dict  # tuned parameters by method name ("savgol", "one_euro")
    iters: int  # BenchConfig.iters
    solver: str  # BenchConfig.solver


@dataclass(frozen=True)
class MethodOutput:
    pred: dict  # joints_world, feet_world, R_w2c, t_w2c (the camera the prediction carries)
    info: Optional[dict] = None  # a refinement's summary (per-clip report), None for the baselines


@dataclass(frozen=True)
class BenchMethod:
    name: str
    kind: str  # "base", "ablation", "diagnostic", "solver"
    run: Callable[["BenchMethod", MethodContext], MethodOutput]
    #: the filter of :func:`~htd_refine.bench.filters.tune_filters` whose tuned parameters it uses
    tuned_filter: Optional[str] = None
    #: HTD-Refine variants: the cue fields removed, and the change to the default RefineConfig
    drop_cues: tuple = ()
    configure: Optional[Callable] = None

    @property
    def refines(self) -> bool:
        return self.run is run_htd


def fk(body, seq) -> tuple[np.ndarray, np.ndarray]:
    """World joints and foot points (float64 numpy) of a sequence."""
    from ..body import pose_sequence

    o = pose_sequence(body, seq)
    return o.joints.double().cpu().numpy(), o.feet.double().cpu().numpy()


def pred_dict(joints, feet, seq) -> dict:
    return {"joints_world": joints, "feet_world": feet, "R_w2c": seq.R_w2c, "t_w2c": seq.t_w2c}


def run_init(m: BenchMethod, ctx: MethodContext) -> MethodOutput:
    return MethodOutput(pred_dict(ctx.joints, ctx.feet, ctx.init_seq))


def run_traj_filter(m: BenchMethod, ctx: MethodContext) -> MethodOutput:
    from .filters import gaussian_traj_filter

    s = gaussian_traj_filter(ctx.init_seq, TRAJ_FILTER_SIGMA)
    return MethodOutput(pred_dict(*fk(ctx.body, s), s))


def run_savgol(m: BenchMethod, ctx: MethodContext) -> MethodOutput:
    from .filters import savgol_joints

    p = ctx.filter_params[m.name]
    return MethodOutput(pred_dict(savgol_joints(ctx.joints, **p), savgol_joints(ctx.feet, **p), ctx.init_seq))


def run_one_euro(m: BenchMethod, ctx: MethodContext) -> MethodOutput:
    from .filters import one_euro_joints

    p = ctx.filter_params[m.name]
    return MethodOutput(pred_dict(one_euro_joints(ctx.joints, ctx.fps, **p), one_euro_joints(ctx.feet, ctx.fps, **p),
                                  ctx.init_seq))


def refine_config(m: BenchMethod, iters: int, solver: str = "lm"):
    """The :class:`~htd_refine.optim.RefineConfig` of an HTD-Refine variant."""
    from ..optim import RefineConfig, SolverConfig

    cfg = RefineConfig(solver=SolverConfig(method=solver, iters=iters), progress=False)
    return m.configure(cfg) if m.configure is not None else cfg


def run_htd(m: BenchMethod, ctx: MethodContext) -> MethodOutput:
    from ..optim import refine

    cues = ctx.cues.replace(**{k: None for k in m.drop_cues}) if m.drop_cues else ctx.cues
    res = refine(ctx.init_seq, ctx.body, cues, refine_config(m, ctx.iters, ctx.solver))
    info = {"scale": float(res.scale), "scale_reason": res.scale_info.get("reason", ""),
            "scale_method": res.scale_info.get("method", ""), "wall_time_s": float(res.wall_time_s),
            "camera_scale_true": float(ctx.init_seq.meta.get("camera_scale", 1.0)), **res.camera, **guard_info(res)}
    return MethodOutput(pred_dict(*fk(ctx.body, res.sequence), res.sequence), info)


def guard_info(res) -> dict:
    """The result guard's verdict and the input-judged figures of one refinement (per-clip worst-case report)."""
    g = res.guard or {}
    attempts = g.get("attempts") or [{}]
    last = attempts[-1].get("figures", {}) if g.get("status") != "fallback_init" else g.get("input", {})
    return {"guard": g.get("status", "off"), "start_applied": bool((res.start or {}).get("applied")),
            "reprojection_px_init": (g.get("input") or {}).get("reprojection_px_mean"),
            "reprojection_px_refined": last.get("reprojection_px_mean"),
            "pose_change_m": (g.get("attempts") or [{}])[-1].get("figures", {}).get("pose_change_m"),
            **{f"{k}_{w}": d.get(k) for k in ("root_travel_m", "jitter", "velocity_residual_mps")
               for w, d in (("init", g.get("input") or {}), ("refined", last))}}


# -- the HTD-Refine variants' changes to the default configuration ------------------------
def _energy(**kw):
    return lambda c: replace(c, energy=replace(c.energy, **kw))


def _postproc(**kw):
    from ..optim.postproc import PostprocConfig

    return lambda c: replace(c, postproc_config=PostprocConfig(**kw))


def _contact_on():
    from ..optim.energy_contact import ContactEnergyConfig

    return ContactEnergyConfig.on()


def _wo_guard(c):
    return replace(c, guard=False, robust_start="off", scale=replace(c.scale, guard=False))


VEL, ACC = ("vel", "vel_conf"), ("acc", "acc_conf")

#: Every method, in the order results list them. Diagnostics: ``htd_wo_scale`` = HTD-Refine without the
#: scale calibration; ``htd_wo_guard`` = without issue 25's robust start, scale guard and result guard (the
#: code before it); ``htd_wo_ground`` = with the post-processing before issue 21 (the paper's lock release, no
#: ground); ``htd_ground_contact`` = with contacts also from the ground (``PostprocConfig.ground_contact_speed``
#: 0.3 m/s); ``htd_ground_contact_depth`` = the same on the lock along the camera ray only; ``htd_contact_energy`` =
#: with the soft contact / ground term in the LM energy (``ContactEnergyConfig.on()``, issue 21 round 3, opt-in).
#: Solver comparison (H2, issue 12): ``htd_refine_lm`` = HTD-Refine with the converged LM solver (``htd_refine`` uses
#: ``BenchConfig.solver``). The ablations remove the cue field, so e.g. scale calibration, which needs the
#: velocity cue, is off without it.
METHODS: tuple[BenchMethod, ...] = (
    BenchMethod("init", "base", run_init),
    BenchMethod("traj_filter", "base", run_traj_filter),
    BenchMethod("savgol", "base", run_savgol, tuned_filter="savgol_joints"),
    BenchMethod("one_euro", "base", run_one_euro, tuned_filter="one_euro_joints"),
    BenchMethod("htd_refine", "base", run_htd),
    BenchMethod("htd_wo_vel", "ablation", run_htd, drop_cues=VEL, configure=_energy(use_vel=False)),
    BenchMethod("htd_wo_acc", "ablation", run_htd, drop_cues=ACC, configure=_energy(use_acc=False)),
    BenchMethod("htd_wo_vel_acc", "ablation", run_htd, drop_cues=VEL + ACC,
                configure=_energy(use_vel=False, use_acc=False)),
    BenchMethod("htd_wo_postproc", "ablation", run_htd, configure=lambda c: replace(c, postproc=False)),
    BenchMethod("htd_wo_scale", "diagnostic", run_htd,
                configure=lambda c: replace(c, scale=replace(c.scale, calibration=False))),
    BenchMethod("htd_wo_guard", "diagnostic", run_htd, configure=_wo_guard),
    BenchMethod("htd_wo_ground", "diagnostic", run_htd, configure=_postproc(release_speed=None, ground=None)),
    BenchMethod("htd_ground_contact", "diagnostic", run_htd,
                configure=_postproc(ground_contact_speed=0.3, ground_contact_depth_only=False)),
    BenchMethod("htd_ground_contact_depth", "diagnostic", run_htd,
                configure=_postproc(ground_contact_speed=0.3, ground_contact_depth_only=True)),
    BenchMethod("htd_contact_energy", "diagnostic", run_htd, configure=lambda c: replace(
        c, energy=replace(c.energy, contact=_contact_on()))),
    BenchMethod("htd_refine_lm", "solver", run_htd,
                configure=lambda c: replace(c, solver=replace(c.solver, method="lm"))),
)
METHOD = {m.name: m for m in METHODS}


def names(*kinds: str) -> tuple[str, ...]:
    """Method names of the given kinds, in table order."""
    return tuple(m.name for m in METHODS if m.kind in kinds)
