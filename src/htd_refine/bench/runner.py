"""The benchmark runner: retargeted mocap GT → virtual camera → simulated HMR init → methods → metrics.

For every test clip, scene kind (``static`` RICH-like, ``moving`` EMDB-like), camera source
(``roots``, ``exact``, ``slam``: which camera the init carries, :func:`htd_refine.bench.simulate.apply_camera_source`)
and simulated initialization (``tram``, ``gvhmr``, ``human3r``) the runner scores, against the GT:

* ``init``: the simulated HMR output itself (TRAM-like *without* its trajectory filter);
* ``traj_filter``: TRAM's Gaussian trajectory filter, σ = 3 frames, on the root path;
* ``savgol`` / ``one_euro``: Savitzky–Golay / One-Euro on the world joints and foot points,
  hyper-parameters tuned once per (init, scene) on a separate **training pool** of clips
  (never on test clips; :func:`htd_refine.bench.filters.tune_filters`);
* ``htd_refine``: the optimizer with the simulated cues (2D keypoints, camera-space
  velocity and acceleration), and the Table 4 ablations ``htd_wo_vel``, ``htd_wo_acc``,
  ``htd_wo_vel_acc`` (the cue field is removed, so e.g. scale calibration, which needs the
  velocity cue, is off without it) and ``htd_wo_postproc``.

Metrics are :func:`htd_refine.metrics.evaluate_motion` per clip; each method's number is the
GVHMR-style pool over clips (concatenate per-frame values, then mean). Camera-frame metrics
use each side's own camera: the GT the true camera, a prediction the camera it carries (the
method's estimated camera; after refinement the scale-calibrated one).

Results are keyed ``{init: {"<scene>/<source>": {method: {metric: value}}}}`` (:func:`scene_key`).

Determinism: every random draw comes from a ``numpy`` generator seeded by
``(seed, clip index, scene, init, purpose)``; the scene, the cues and the SLAM camera errors of a
clip do not depend on the init, and the init's errors do not depend on the camera source, so all
inits, sources and methods of a clip see the same camera and cues. Torch runs on one
thread per worker (faster for these small tensors, and reproducible).
"""
from __future__ import annotations

import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from ..metrics import METRIC_KEYS, aggregate, evaluate_motion
from .feet import FEET_KEYS, feet_per_frame, gt_reference
from .retarget import GroundTruth

#: every pooled column: the paper's metrics, then the feet and amplitude ones (:mod:`.feet`, issue 21)
ALL_KEYS = METRIC_KEYS + tuple(k for k in FEET_KEYS if k not in METRIC_KEYS)

INITS = ("tram", "gvhmr", "human3r")
SCENES = ("static", "moving")
#: Camera sources (:data:`htd_refine.bench.simulate.CAMERA_SOURCES`).
CAMERA_SOURCES = ("roots", "exact", "slam")
BASE_METHODS = ("init", "traj_filter", "savgol", "one_euro", "htd_refine")
ABLATION_METHODS = ("htd_wo_vel", "htd_wo_acc", "htd_wo_vel_acc", "htd_wo_postproc")
ALL_METHODS = BASE_METHODS + ABLATION_METHODS
#: Diagnostics run only when named: ``htd_wo_scale`` = HTD-Refine without the scale calibration;
#: ``htd_wo_guard`` = without issue 25's robust start, scale guard and result guard (the code before it);
#: ``htd_wo_ground`` = with the post-processing before issue 21 (the paper's lock release, no ground);
#: ``htd_ground_contact`` = with contacts also from the ground (``PostprocConfig.ground_contact_speed`` 0.3 m/s);
#: ``htd_ground_contact_depth`` = the same on the lock along the camera ray only.
DIAGNOSTIC_METHODS = ("htd_wo_scale", "htd_wo_guard", "htd_wo_ground", "htd_ground_contact", "htd_ground_contact_depth")
#: Solver comparison (H2, issue 12), run only when named, for every init and scene:
#: ``htd_refine_lm`` = HTD-Refine with the converged LM solver (``htd_refine`` uses ``BenchConfig.solver``).
SOLVER_METHODS = ("htd_refine_lm",)
KNOWN_METHODS = ALL_METHODS + DIAGNOSTIC_METHODS + SOLVER_METHODS
HTD_METHODS = ("htd_refine",) + ABLATION_METHODS + DIAGNOSTIC_METHODS + SOLVER_METHODS
#: Filter names of :func:`~htd_refine.bench.filters.tune_filters` behind each baseline key.
TUNED_FILTERS = {"savgol": "savgol_joints", "one_euro": "one_euro_joints"}
#: TRAM's trajectory filter: Gaussian σ in frames (fixed, as in TRAM; not tuned).
TRAJ_FILTER_SIGMA = 3.0
#: Joints drawn in the dynamics plots (SMPL indices): left ankle and right wrist.
PLOT_JOINTS = (7, 21)
PLOT_JOINT_NAMES = ("left ankle", "right wrist")

_SCENE_CODE = {"static": 0, "moving": 1}
_INIT_CODE = {"tram": 0, "gvhmr": 1, "human3r": 2}
_PURPOSE = {"scene": 0, "init": 1, "cues": 2, "camera": 3, "offset": 4, "slam_scale": 5}
#: Clip indices of the training pool are offset so they never share a stream with test clips.
TRAIN_INDEX_OFFSET = 100_000


@dataclass
class BenchConfig:
    """What to run.

    scenes / inits / methods: subsets of :data:`SCENES`, :data:`INITS`, :data:`ALL_METHODS`.
    camera_sources: subset of :data:`CAMERA_SOURCES` (the camera each init carries).
    ablation_inits: inits for which the ablation (and diagnostic) methods run (Table 4 is TRAM only); None = all.
    ablation_scenes: scenes for which they run (Table 4 is EMDB, i.e. ``("moving",)``); None = all.
    seed: root seed of every random draw.
    iters: Adam iterations of the optimizer (paper: 1,500).
    max_frames: clips longer than this are cropped to their central ``max_frames`` frames.
    min_frames: shorter clips (or glitch-split segments) are skipped.
    cues: ``"sim"`` (simulated PVA-like cues) or ``"pva"`` (PVA-Net on the simulated 2D keypoints).
    pva_model: checkpoint for ``cues="pva"``.
    workers: processes over (clip, scene, init) tasks (each one torch thread).
    plots_dir / plot_clips: write dynamics plots of the first ``plot_clips`` test clips here.
    filter_params: tuned filter parameters to reuse (``{init: {scene: {key: params}}}``), else tuned.
    progress: report progress over tasks (a bar on a terminal, a line every few seconds otherwise).
    """

    scenes: Sequence[str] = SCENES
    camera_sources: Sequence[str] = ("roots",)
    inits: Sequence[str] = INITS
    methods: Sequence[str] = BASE_METHODS
    ablation_inits: Optional[Sequence[str]] = ("tram",)
    ablation_scenes: Optional[Sequence[str]] = None
    seed: int = 0
    iters: int = 1500
    #: solver of the htd_* methods ("lm" = refine's default, "adam" = the paper's schedule);
    #: htd_refine_lm is always "lm" (side by side with --solver adam)
    solver: str = "lm"
    max_frames: int = 300
    min_frames: int = 30
    cues: str = "sim"
    pva_model: Optional[str] = None
    workers: int = 1
    plots_dir: Optional[str] = None
    plot_clips: int = 2
    filter_params: Optional[dict] = None
    progress: bool = True
    #: stress scenarios (:mod:`htd_refine.bench.stress`): camera-space offset |δ| range (m) between
    #: init and keypoints, and the SLAM layout-scale range (log-uniform); None = off / the default U(0.7, 1.3)
    offset_m: Optional[Sequence[float]] = None
    slam_scales: Optional[Sequence[float]] = None

    def validate(self) -> None:
        for name, vals, known in (("scenes", self.scenes, SCENES), ("camera sources", self.camera_sources, CAMERA_SOURCES),
                                  ("inits", self.inits, INITS),
                                  ("methods", self.methods, KNOWN_METHODS)):
            bad = [v for v in vals if v not in known]
            if bad or not vals:
                raise ValueError(f"{name}: unknown or empty {bad or list(vals)}; choose from {', '.join(known)}")
        if self.cues not in ("sim", "pva"):
            raise ValueError(f"cues must be 'sim' or 'pva', got {self.cues!r}")
        if self.iters < 0 or self.max_frames < 8:
            raise ValueError("iters must be >= 0 and max_frames >= 8")

    def methods_for(self, init: str, scene: Optional[str] = None) -> list[str]:
        ok_init = self.ablation_inits is None or init in self.ablation_inits
        ok_scene = scene is None or self.ablation_scenes is None or scene in self.ablation_scenes
        if ok_init and ok_scene:
            return list(self.methods)
        return [m for m in self.methods if m not in ABLATION_METHODS + DIAGNOSTIC_METHODS]


# ---------------------------------------------------------------------------------------
# clips
# ---------------------------------------------------------------------------------------


def crop_gt(gt: GroundTruth, max_frames: int) -> GroundTruth:
    """The central ``max_frames`` frames of a clip (the whole clip if shorter); keeps ``.subset``."""
    T = gt.num_frames
    if T <= max_frames:
        return gt
    s = (T - max_frames) // 2
    kw = {k: np.asarray(getattr(gt, k))[s:s + max_frames] for k in ("global_orient", "body_pose", "transl", "joints", "coco17", "feet")}
    out = replace(gt, name=f"{gt.name}[{s}:{s + max_frames}]", **kw)
    if hasattr(gt, "subset"):
        out.subset = gt.subset  # type: ignore[attr-defined]
    return out


def prepare_clips(gts: Sequence[GroundTruth], max_frames: int, min_frames: int) -> list[GroundTruth]:
    return [crop_gt(g, max_frames) for g in gts if g.num_frames >= min_frames]


def rng_for(seed: int, clip: int, scene: str, init: Optional[str], purpose: str) -> np.random.Generator:
    """The generator of one draw; ``init`` None for draws shared by all inits (scene, cues)."""
    ic = 9 if init is None else _INIT_CODE[init]
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(clip), _SCENE_CODE[scene], ic, _PURPOSE[purpose]]))


def make_scene_for(gt: GroundTruth, kind: str, seed: int, clip: int):
    from .scenes import make_scene

    return make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, rng_for(seed, clip, kind, None, "scene"))


def scene_key(kind: str, source: str) -> str:
    """Result key of a scene kind seen through a camera source, e.g. ``"moving/exact"``."""
    return f"{kind}/{source}"


def simulate_init(gt: GroundTruth, scene, init: str, seed: int, clip: int, body, source: str = "roots",
                  offset_m=None, slam_scales=None):
    from .simulate import MODELS, _rest_pelvis, apply_camera_source, simulate
    from .stress import camera_space_offset, draw_offset, slam_errors

    seq = simulate(gt, scene, MODELS[init](), rng_for(seed, clip, scene.kind, init, "init"), body=body)
    J0 = _rest_pelvis(gt.family, body)
    slam, forced = slam_errors(slam_scales, rng_for(seed, clip, scene.kind, None, "slam_scale"))
    seq = apply_camera_source(seq, scene, source, rng_for(seed, clip, scene.kind, None, "camera"), J0, slam=slam,
                              scale=forced)
    if offset_m:  # the same offset for every init and source of a (clip, scene)
        seq = camera_space_offset(seq, draw_offset(rng_for(seed, clip, scene.kind, None, "offset"), seq, J0, tuple(offset_m)))
    return seq


# ---------------------------------------------------------------------------------------
# evaluation helpers
# ---------------------------------------------------------------------------------------


def _fk(body, seq) -> tuple[np.ndarray, np.ndarray]:
    from ..body import pose_sequence

    o = pose_sequence(body, seq)
    return o.joints.double().cpu().numpy(), o.feet.double().cpu().numpy()


def _pred(joints, feet, seq) -> dict:
    return {"joints_world": joints, "feet_world": feet, "R_w2c": seq.R_w2c, "t_w2c": seq.t_w2c}


def _gt_dict(gt: GroundTruth, scene) -> dict:
    return {"joints_world": gt.joints, "feet_world": gt.feet, "R_w2c": scene.R_w2c, "t_w2c": scene.t_w2c}


def _to_cam(joints, R, t) -> np.ndarray:
    return np.einsum("tij,tnj->tni", np.asarray(R, np.float64), joints) + np.asarray(t, np.float64)[:, None]


def _strip_cues(cues, method: str):
    if method == "htd_wo_vel":
        return cues.replace(vel=None, vel_conf=None)
    if method == "htd_wo_acc":
        return cues.replace(acc=None, acc_conf=None)
    if method == "htd_wo_vel_acc":
        return cues.replace(vel=None, vel_conf=None, acc=None, acc_conf=None)
    return cues


def _refine_config(method: str, iters: int, solver: str = "lm"):
    from ..optim import RefineConfig
    from ..optim.postproc import PostprocConfig

    pp = {"htd_wo_ground": PostprocConfig(release_speed=None, ground=None),
          "htd_ground_contact": PostprocConfig(ground_contact_speed=0.3, ground_contact_depth_only=False),
          "htd_ground_contact_depth": PostprocConfig(ground_contact_speed=0.3, ground_contact_depth_only=True)}.get(
        method, PostprocConfig())
    return RefineConfig(postproc_config=pp, iters=iters, solver="lm" if method == "htd_refine_lm" else solver, use_vel=method not in ("htd_wo_vel", "htd_wo_vel_acc"),
                        use_acc=method not in ("htd_wo_acc", "htd_wo_vel_acc"),
                        postproc=method != "htd_wo_postproc", scale_calibration=method != "htd_wo_scale", progress=False,
                        **({"guard": False, "robust_start": "off", "scale_guard": False} if method == "htd_wo_guard" else {}))


def make_cues(gt: GroundTruth, scene, init_seq, cfg: BenchConfig, clip: int, ranges: Optional[dict]):
    """Cues of one (clip, scene): simulated, or PVA-Net run on the simulated 2D keypoints."""
    from .cues_sim import simulate_cues

    r = (ranges or {}).get(scene.kind, {})
    cues, _ = simulate_cues(gt, scene, rng_for(cfg.seed, clip, scene.kind, None, "cues"),
                            vel_range=tuple(r["vel"]) if "vel" in r else None,
                            acc_range=tuple(r["acc"]) if "acc" in r else None)
    if cfg.cues == "sim":
        return cues
    predict_cues = load_pva_predictor()
    seq = init_seq.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf)
    return predict_cues(seq, cfg.pva_model)


def load_pva_predictor():
    """``htd_refine.cues.predict.predict_cues`` or a clear error if this install lacks it."""
    from ..io.npz import InputError

    try:
        from ..cues.predict import predict_cues
    except ImportError as e:
        raise InputError(f"--cues pva needs htd_refine.cues.predict.predict_cues, which this install lacks ({e}); "
                         "use --cues sim") from None
    return predict_cues


# ---------------------------------------------------------------------------------------
# one task: (clip, scene, init)
# ---------------------------------------------------------------------------------------


@dataclass
class TaskResult:
    clip: int
    scene: str
    init: str
    per_frame: dict  # method -> metric -> per-frame array
    metrics: dict  # method -> metric -> clip mean
    seconds: dict  # method -> wall seconds
    refine_info: dict = field(default_factory=dict)
    source: str = "roots"


def run_task(gt: GroundTruth, clip: int, scene_kind: str, init: str, cfg: BenchConfig, filter_params: dict,
             ranges: Optional[dict], body, plot: bool = False, source: str = "roots") -> TaskResult:
    """All requested methods of one (clip, scene, camera source, init)."""
    from .filters import gaussian_traj_filter, one_euro_joints, savgol_joints
    from ..optim import refine

    scene = make_scene_for(gt, scene_kind, cfg.seed, clip)
    init_seq = simulate_init(gt, scene, init, cfg.seed, clip, body, source, cfg.offset_m, cfg.slam_scales)
    g = _gt_dict(gt, scene)
    methods = cfg.methods_for(init, scene_kind)
    cues = make_cues(gt, scene, init_seq, cfg, clip, ranges) if any(m in HTD_METHODS for m in methods) else None
    fps = gt.fps
    j0, f0 = _fk(body, init_seq)
    per_frame, metrics, seconds, info, plotted = {}, {}, {}, {}, {}
    for m in methods:
        t0 = time.perf_counter()
        if m == "init":
            pred = _pred(j0, f0, init_seq)
        elif m == "traj_filter":
            s = gaussian_traj_filter(init_seq, TRAJ_FILTER_SIGMA)
            pred = _pred(*_fk(body, s), s)
        elif m == "savgol":
            p = filter_params["savgol"]
            pred = _pred(savgol_joints(j0, **p), savgol_joints(f0, **p), init_seq)
        elif m == "one_euro":
            p = filter_params["one_euro"]
            pred = _pred(one_euro_joints(j0, fps, **p), one_euro_joints(f0, fps, **p), init_seq)
        else:
            res = refine(init_seq, body, _strip_cues(cues, m), _refine_config(m, cfg.iters, cfg.solver))
            pred = _pred(*_fk(body, res.sequence), res.sequence)
            info[m] = {"scale": float(res.scale), "scale_reason": res.scale_info.get("reason", ""),
                       "scale_method": res.scale_info.get("method", ""), "wall_time_s": float(res.wall_time_s),
                       "camera_scale_true": float(init_seq.meta.get("camera_scale", 1.0)), **res.camera,
                       **guard_info(res)}
        ev = evaluate_motion(pred, g, fps=fps)
        seconds[m] = time.perf_counter() - t0
        per_frame[m] = {k: np.asarray(ev.per_frame[k], np.float64) for k in METRIC_KEYS}
        per_frame[m].update(feet_per_frame(pred["joints_world"], pred["feet_world"], gt))
        metrics[m] = {k: float(aggregate([per_frame[m][k]])) for k in ALL_KEYS}
        if plot and m in ("init", "htd_refine"):
            plotted[m] = _to_cam(pred["joints_world"], pred["R_w2c"], pred["t_w2c"])
    if plot and cfg.plots_dir and "init" in plotted:
        from ..viz import plot_dynamics

        motions = {"GT": _to_cam(gt.joints, scene.R_w2c, scene.t_w2c), f"init ({init})": plotted["init"]}
        if "htd_refine" in plotted:
            motions["refined (HTD-Refine)"] = plotted["htd_refine"]
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in gt.name)
        plot_dynamics(os.path.join(cfg.plots_dir, f"dynamics_{clip:03d}_{safe}_{init}_{scene_kind}_{source}.png"), motions, fps,
                      PLOT_JOINTS, PLOT_JOINT_NAMES, title=f"{gt.name}: {init} init, {scene_kind} camera, {source} (camera frame)")
    return TaskResult(clip, scene_kind, init, per_frame, metrics, seconds, info, source)


def guard_info(res) -> dict:
    """The result guard's verdict and the input-judged figures of one refinement (per-clip worst-case report)."""
    g = res.guard or {}
    last = (g.get("attempts") or [{}])[-1].get("figures", {}) if g.get("status") != "fallback_init" else g.get("input", {})
    return {"guard": g.get("status", "off"), "start_applied": bool((res.start or {}).get("applied")),
            "reprojection_px_init": (g.get("input") or {}).get("reprojection_px_mean"),
            "reprojection_px_refined": last.get("reprojection_px_mean"),
            "pose_change_m": (g.get("attempts") or [{}])[-1].get("figures", {}).get("pose_change_m"),
            **{f"{k}_{w}": d.get(k) for k in ("root_travel_m", "jitter", "velocity_residual_mps")
               for w, d in (("init", g.get("input") or {}), ("refined", last))}}


def _worker(args):
    import torch

    torch.set_num_threads(1)
    return run_task(*args)


# ---------------------------------------------------------------------------------------
# filter tuning on the training pool
# ---------------------------------------------------------------------------------------


def tune_on_training(train: Sequence[GroundTruth], cfg: BenchConfig, body) -> dict:
    """``{init: {scene_key: {"savgol": params, "one_euro": params, "_tuning": details}}}`` from training clips only."""
    from .filters import DEFAULT_GRIDS, tune_filters

    if not train:
        raise ValueError("the training pool is empty: Savitzky–Golay and One-Euro need training clips to tune on")
    grids = {name: DEFAULT_GRIDS[name] for name in TUNED_FILTERS.values()}
    out: dict = {}
    for init in cfg.inits:
        out[init] = {}
        for kind in cfg.scenes:
            for source in cfg.camera_sources:
                pairs = []
                for i, gt in enumerate(train):
                    idx = TRAIN_INDEX_OFFSET + i
                    scene = make_scene_for(gt, kind, cfg.seed, idx)
                    pred = simulate_init(gt, scene, init, cfg.seed, idx, body, source)
                    # tune_filters moves both sides to the camera with pred's (estimated) camera,
                    # unlike the test evaluation (GT: true camera); only its tuning objective sees this.
                    pairs.append((pred, gt))
                res = tune_filters(pairs, body=body, grids=grids)
                key_ = scene_key(kind, source)
                out[init][key_] = {key: dict(res[name]["params"]) for key, name in TUNED_FILTERS.items()}
                out[init][key_]["_tuning"] = {key: {"objective": _finite_or_none(res[name]["objective"]),
                                                     "raw_objective": _finite_or_none(res[name]["raw_objective"])}
                                              for key, name in TUNED_FILTERS.items()}
    return out


def cue_ranges(train: Sequence[GroundTruth], cfg: BenchConfig) -> dict:
    """PCE reference ranges (vel m/s, acc m/s²) per scene kind, pooled over the training pool's cameras."""
    from .cues_sim import reference_ranges

    out = {}
    for kind in cfg.scenes:
        scenes = [make_scene_for(gt, kind, cfg.seed, TRAIN_INDEX_OFFSET + i) for i, gt in enumerate(train)]
        v, a = reference_ranges(list(train), scenes)
        out[kind] = {"vel": [float(v[0]), float(v[1])], "acc": [float(a[0]), float(a[1])]}
    return out


# ---------------------------------------------------------------------------------------
# the whole benchmark
# ---------------------------------------------------------------------------------------


def machine_info() -> dict:
    model = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import torch

    from .. import __version__

    return {"platform": platform.platform(), "cpu_model": model or platform.processor(), "nproc": os.cpu_count(),
            "python": sys.version.split()[0], "numpy": np.__version__, "torch": torch.__version__,
            "htd_refine": __version__, "device": "cpu"}


def _clip_meta(g: GroundTruth) -> dict:
    return {"name": g.name, "subset": getattr(g, "subset", ""), "source": g.source, "frames": g.num_frames, "fps": g.fps,
            "fit_error_mm_mean": float(g.fit_error_mm_mean)}


def run_benchmark(test: Sequence[GroundTruth], train: Sequence[GroundTruth], cfg: BenchConfig = BenchConfig(),
                  body=None, extra_meta: Optional[dict] = None) -> dict:
    """Run everything and return the JSON-able result.

    test: evaluation clips (:class:`GroundTruth`, already cropped or not: they are cropped here).
    train: training clips, used only to tune Savitzky–Golay / One-Euro and for the cue PCE ranges.
    Returns ``{init: {"<scene>/<source>": {method: {metric: value}}}, "_meta": {...}}`` with metric keys
    :data:`htd_refine.metrics.METRIC_KEYS` (units in :data:`htd_refine.metrics.METRIC_UNITS`).
    """
    import torch

    from .retarget import few_threads

    cfg.validate()
    t_start = time.perf_counter()
    if body is None:
        from ..body.skeleton import SkeletonBody

        body = SkeletonBody(family=(test[0].family if test else "smplx"))
    test = prepare_clips(test, cfg.max_frames, cfg.min_frames)
    train = prepare_clips(train, cfg.max_frames, cfg.min_frames)
    if not test:
        raise ValueError(f"no test clip has at least {cfg.min_frames} frames")
    test_sources = {g.source for g in test if g.source}
    leaked = [g.name for g in train if g.source and g.source in test_sources]
    if leaked:
        raise ValueError(f"training and test pools share clips {leaked[:5]}: filters must be tuned on other clips")
    if cfg.cues == "pva":
        from ..cues.predict import resolve_model_path

        cfg.pva_model = str(resolve_model_path(cfg.pva_model))  # None = the shipped model
        load_pva_predictor()
    if cfg.plots_dir:
        os.makedirs(cfg.plots_dir, exist_ok=True)

    need_filters = any(m in TUNED_FILTERS for m in cfg.methods)
    timings = {}
    with few_threads(1), torch.no_grad():
        t0 = time.perf_counter()
        if cfg.filter_params is not None:
            fparams = cfg.filter_params
        elif need_filters:
            fparams = tune_on_training(train, cfg, body)
        else:
            fparams = {}
        timings["filter_tuning_s"] = time.perf_counter() - t0
        ranges = cue_ranges(train, cfg) if train else None

    tasks = []
    for ci, gt in enumerate(test):
        for kind in cfg.scenes:
            for source in cfg.camera_sources:
                for init in cfg.inits:
                    fp = fparams.get(init, {}).get(scene_key(kind, source), {})
                    if need_filters:
                        missing = [k for k in TUNED_FILTERS if k in cfg.methods and k not in fp]
                        if missing:
                            raise ValueError(f"no tuned parameters for {missing} ({init}, {scene_key(kind, source)})")
                    tasks.append((gt, ci, kind, init, cfg, fp, ranges, body, ci < cfg.plot_clips and bool(cfg.plots_dir),
                                  source))

    from ..core.progress import Progress

    # A bar on a terminal; in logs and batch workers a short line every few seconds.
    bar = Progress(cfg.progress, len(tasks), "bench (clip, scene, init)", unit="task")
    results: list[TaskResult] = []
    t0 = time.perf_counter()
    if cfg.workers > 1 and len(tasks) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # Longest tasks first (they hold the HTD ablations) keeps the workers busy to the end.
        order = sorted(range(len(tasks)), key=lambda i: -(tasks[i][0].num_frames * len(cfg.methods_for(tasks[i][3], tasks[i][2]))))
        with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_worker, tasks[i]): i for i in order}
            from concurrent.futures import as_completed

            for fut in as_completed(futs):
                results.append(fut.result())
                bar.advance()
    else:
        with few_threads(1):
            for t in tasks:
                results.append(run_task(*t))
                bar.advance()
    bar.close()
    timings["tasks_s"] = time.perf_counter() - t0
    results.sort(key=lambda r: (r.clip, cfg.scenes.index(r.scene) if r.scene in cfg.scenes else 0,
                                CAMERA_SOURCES.index(r.source), INITS.index(r.init)))

    out: dict = {}
    per_clip = []
    method_seconds: dict = {}
    for init in cfg.inits:
        out[init] = {}
        for kind in cfg.scenes:
            for source in cfg.camera_sources:
                rs = [r for r in results if r.init == init and r.scene == kind and r.source == source]
                key = scene_key(kind, source)
                out[init][key] = {}
                for m in cfg.methods_for(init, kind):
                    out[init][key][m] = {k: _finite_or_none(aggregate([r.per_frame[m][k] for r in rs])) for k in ALL_KEYS}
    for r in results:
        per_clip.append({"clip": test[r.clip].name, "scene": r.scene, "camera_source": r.source, "init": r.init,
                         "metrics": {m: {k: _finite_or_none(v) for k, v in d.items()} for m, d in r.metrics.items()},
                         "refine": r.refine_info})
        for m, s in r.seconds.items():
            method_seconds.setdefault(m, []).append(s)
    from ..metrics import jitter

    # The GT's own jitter: the floor a faithful motion sits at (retargeted mocap is not jerk-free).
    gt_jitter = _finite_or_none(aggregate([jitter(g.joints, g.fps, per_frame=True) for g in test]))
    timings["total_s"] = time.perf_counter() - t_start
    cfg_meta = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items() if k != "filter_params"}
    out["_meta"] = {
        "seed": cfg.seed, "config": cfg_meta, "clips": [_clip_meta(g) for g in test],
        "train_clips": [_clip_meta(g) for g in train], "filter_params": fparams, "traj_filter_sigma_frames": TRAJ_FILTER_SIGMA,
        "gt_jitter": gt_jitter, "gt_feet": gt_reference(test), "cue_ranges": ranges, "machine": machine_info(), "wall_time_s": timings["total_s"], "timings_s": timings,
        "method_seconds_mean": {m: float(np.mean(v)) for m, v in method_seconds.items()},
        "pooling": "per-frame values of all clips concatenated, then mean (GVHMR style)",
        "per_clip": per_clip, **(extra_meta or {}),
    }
    return out


def _finite_or_none(x: float):
    x = float(x)
    return x if math.isfinite(x) else None


__all__ = ["CAMERA_SOURCES", "scene_key", "ALL_METHODS", "KNOWN_METHODS", "DIAGNOSTIC_METHODS", "BASE_METHODS", "ABLATION_METHODS", "INITS", "SCENES", "BenchConfig", "TaskResult", "crop_gt",
           "prepare_clips", "rng_for", "run_task", "run_benchmark", "tune_on_training", "cue_ranges", "machine_info"]
