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

The methods are a table of objects (:data:`htd_refine.bench.methods.METHODS`).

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
from dataclasses import asdict, dataclass, replace
from typing import Optional, Sequence

import numpy as np

from ..core.cue_gates import DEFAULT_CUE_GATE
from ..metrics import aggregate
from .feet import gt_reference
from .methods import METHOD, METHODS, RESTRICTED_KINDS, TRAJ_FILTER_SIGMA, fk, names, pred_dict
from .retarget import GroundTruth
from .scenes import CAMERA_REGIMES, HELD_OUT_REGIMES
from .task import (  # noqa: F401 (re-exported)
    ALL_KEYS,
    BenchTask,
    TaskResult,
    _gt_dict,
    _worker,
    load_pva_predictor,
    make_cues,
    make_scene_for,
    rng_for,
    run_task,
    scene_key,
    simulate_init,
)

INITS = ("tram", "gvhmr", "human3r")
SCENES = ("static", "moving")
#: Camera regimes (issue 27, :data:`htd_refine.bench.scenes.CAMERA_REGIMES`; ``bench --camera-regime``); the
#: default benchmark keeps :data:`SCENES`. ``orbit`` is held out of PVA-Net's training.
KNOWN_SCENES = SCENES + CAMERA_REGIMES
#: Camera sources (:data:`htd_refine.bench.simulate.CAMERA_SOURCES`).
CAMERA_SOURCES = ("roots", "exact", "slam")
#: Method names by kind (:data:`~htd_refine.bench.methods.METHODS`): the comparison and Table 4 run by default;
#: diagnostics and the solver comparison (H2, issue 12: for every init and scene) only when named.
BASE_METHODS = names("base")
ABLATION_METHODS = names("ablation")
ALL_METHODS = BASE_METHODS + ABLATION_METHODS
DIAGNOSTIC_METHODS = names("diagnostic")
SOLVER_METHODS = names("solver")
KNOWN_METHODS = ALL_METHODS + DIAGNOSTIC_METHODS + SOLVER_METHODS
#: Filter names of :func:`~htd_refine.bench.filters.tune_filters` behind each baseline key.
TUNED_FILTERS = {m.name: m.tuned_filter for m in METHODS if m.tuned_filter}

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
    pva_model: checkpoint for ``cues="pva"``; cue_gate: its gates, as ``refine --cue-gate`` (htd_refine.cues.gate).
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
    cue_gate: str = DEFAULT_CUE_GATE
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
        for name, vals, known in (
            ("scenes", self.scenes, KNOWN_SCENES),
            ("camera sources", self.camera_sources, CAMERA_SOURCES),
            ("inits", self.inits, INITS),
            ("methods", self.methods, KNOWN_METHODS),
        ):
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
        return [m for m in self.methods if METHOD[m].kind not in RESTRICTED_KINDS]


#: names benchmarks/ and tests import from here (they live in :mod:`.methods` and :mod:`.task`)
_fk, _pred = fk, pred_dict


# ---------------------------------------------------------------------------------------
# clips
# ---------------------------------------------------------------------------------------


def crop_gt(gt: GroundTruth, max_frames: int) -> GroundTruth:
    """The central ``max_frames`` frames of a clip (the whole clip if shorter); keeps ``.subset``."""
    T = gt.num_frames
    if T <= max_frames:
        return gt
    s = (T - max_frames) // 2
    kw = {
        k: np.asarray(getattr(gt, k))[s : s + max_frames]
        for k in ("global_orient", "body_pose", "transl", "joints", "coco17", "feet")
    }
    out = replace(gt, name=f"{gt.name}[{s}:{s + max_frames}]", **kw)
    if hasattr(gt, "subset"):
        out.subset = gt.subset  # type: ignore[attr-defined]
    return out


def prepare_clips(gts: Sequence[GroundTruth], max_frames: int, min_frames: int) -> list[GroundTruth]:
    return [crop_gt(g, max_frames) for g in gts if g.num_frames >= min_frames]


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
                out[init][key_]["_tuning"] = {
                    key: {
                        "objective": _finite_or_none(res[name]["objective"]),
                        "raw_objective": _finite_or_none(res[name]["raw_objective"]),
                    }
                    for key, name in TUNED_FILTERS.items()
                }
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

    return {
        "platform": platform.platform(),
        "cpu_model": model or platform.processor(),
        "nproc": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "torch": torch.__version__,
        "htd_refine": __version__,
        "device": "cpu",
    }


def _clip_meta(g: GroundTruth) -> dict:
    return {
        "name": g.name,
        "subset": getattr(g, "subset", ""),
        "source": g.source,
        "frames": g.num_frames,
        "fps": g.fps,
        "fit_error_mm_mean": float(g.fit_error_mm_mean),
    }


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
    test, train = _check_pools(test, train, cfg)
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

    tasks = make_tasks(test, cfg, fparams, ranges, body, need_filters)
    t0 = time.perf_counter()
    results = run_tasks(tasks, cfg)
    timings["tasks_s"] = time.perf_counter() - t0
    results.sort(
        key=lambda r: (
            r.clip,
            cfg.scenes.index(r.scene) if r.scene in cfg.scenes else 0,
            CAMERA_SOURCES.index(r.source),
            INITS.index(r.init),
        )
    )
    out = pool_results(results, cfg)
    out["_meta"] = _meta(test, train, cfg, results, fparams, ranges, timings, t_start, extra_meta)
    return out


def _check_pools(test, train, cfg: BenchConfig):
    """The cropped test and training pools; no clip in both (filters are tuned on other clips)."""
    test = prepare_clips(test, cfg.max_frames, cfg.min_frames)
    train = prepare_clips(train, cfg.max_frames, cfg.min_frames)
    if not test:
        raise ValueError(f"no test clip has at least {cfg.min_frames} frames")
    test_sources = {g.source for g in test if g.source}
    leaked = [g.name for g in train if g.source and g.source in test_sources]
    if leaked:
        raise ValueError(f"training and test pools share clips {leaked[:5]}: filters must be tuned on other clips")
    return test, train


def make_tasks(test, cfg: BenchConfig, fparams: dict, ranges, body, need_filters: bool) -> list[BenchTask]:
    """One :class:`BenchTask` per (test clip, scene, camera source, init)."""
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
                    tasks.append(
                        BenchTask(
                            gt,
                            ci,
                            kind,
                            init,
                            cfg,
                            fp,
                            ranges,
                            body,
                            ci < cfg.plot_clips and bool(cfg.plots_dir),
                            source,
                        )
                    )
    return tasks


def run_tasks(tasks: list[BenchTask], cfg: BenchConfig) -> list[TaskResult]:
    """Every task, in ``cfg.workers`` processes (one torch thread each), in completion order."""
    from ..core.progress import Progress
    from .retarget import few_threads

    # A bar on a terminal; in logs and batch workers a short line every few seconds.
    bar = Progress(cfg.progress, len(tasks), "bench (clip, scene, init)", unit="task")
    results: list[TaskResult] = []
    if cfg.workers > 1 and len(tasks) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Longest tasks first (they hold the HTD ablations) keeps the workers busy to the end.
        order = sorted(
            range(len(tasks)),
            key=lambda i: -(tasks[i].gt.num_frames * len(cfg.methods_for(tasks[i].init, tasks[i].scene))),
        )
        with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_worker, tasks[i]): i for i in order}
            for fut in as_completed(futs):
                results.append(fut.result())
                bar.advance()
    else:
        with few_threads(1):
            for t in tasks:
                results.append(run_task(t))
                bar.advance()
    bar.close()
    return results


def pool_results(results: list[TaskResult], cfg: BenchConfig) -> dict:
    """``{init: {"<scene>/<source>": {method: {metric: pooled value}}}}`` (per-frame values concatenated, then mean)."""
    out: dict = {}
    for init in cfg.inits:
        out[init] = {}
        for kind in cfg.scenes:
            for source in cfg.camera_sources:
                rs = [r for r in results if r.init == init and r.scene == kind and r.source == source]
                key = scene_key(kind, source)
                out[init][key] = {}
                for m in cfg.methods_for(init, kind):
                    out[init][key][m] = {
                        k: _finite_or_none(aggregate([r.per_frame[m][k] for r in rs])) for k in ALL_KEYS
                    }
    return out


def _meta(
    test, train, cfg: BenchConfig, results, fparams, ranges, timings: dict, t_start: float, extra_meta: Optional[dict]
) -> dict:
    """The result's ``_meta``: configuration, clips, tuned filters, per-clip metrics, machine and timings."""
    from ..metrics import jitter

    per_clip = []
    method_seconds: dict = {}
    for r in results:
        per_clip.append(
            {
                "clip": test[r.clip].name,
                "scene": r.scene,
                "camera_source": r.source,
                "init": r.init,
                "metrics": {m: {k: _finite_or_none(v) for k, v in d.items()} for m, d in r.metrics.items()},
                "refine": r.refine_info,
            }
        )
        for m, s in r.seconds.items():
            method_seconds.setdefault(m, []).append(s)
    # The GT's own jitter: the floor a faithful motion sits at (retargeted mocap is not jerk-free).
    gt_jitter = _finite_or_none(aggregate([jitter(g.joints, g.fps, per_frame=True) for g in test]))
    timings["total_s"] = time.perf_counter() - t_start
    cfg_meta = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items() if k != "filter_params"}
    return {
        "seed": cfg.seed,
        "config": cfg_meta,
        "clips": [_clip_meta(g) for g in test],
        "train_clips": [_clip_meta(g) for g in train],
        "filter_params": fparams,
        "traj_filter_sigma_frames": TRAJ_FILTER_SIGMA,
        "gt_jitter": gt_jitter,
        "gt_feet": gt_reference(test),
        "cue_ranges": ranges,
        "machine": machine_info(),
        "wall_time_s": timings["total_s"],
        "timings_s": timings,
        "method_seconds_mean": {m: float(np.mean(v)) for m, v in method_seconds.items()},
        "pooling": "per-frame values of all clips concatenated, then mean (GVHMR style)",
        "per_clip": per_clip,
        **(extra_meta or {}),
    }


def _finite_or_none(x: float):
    x = float(x)
    return x if math.isfinite(x) else None


__all__ = [
    "KNOWN_SCENES",
    "CAMERA_REGIMES",
    "HELD_OUT_REGIMES",
    "CAMERA_SOURCES",
    "scene_key",
    "ALL_METHODS",
    "KNOWN_METHODS",
    "DIAGNOSTIC_METHODS",
    "BASE_METHODS",
    "ABLATION_METHODS",
    "INITS",
    "SCENES",
    "BenchConfig",
    "TaskResult",
    "crop_gt",
    "prepare_clips",
    "rng_for",
    "BenchTask",
    "run_task",
    "run_benchmark",
    "tune_on_training",
    "cue_ranges",
    "machine_info",
]
