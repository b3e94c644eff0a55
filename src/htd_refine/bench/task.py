"""One task of the benchmark (:mod:`htd_refine.bench.runner`): a (clip, scene, camera source, init) simulated,
then every requested method (:data:`htd_refine.bench.methods.METHODS`) run and scored against the GT.

Determinism: every random draw comes from a ``numpy`` generator seeded by
``(seed, clip index, scene, init, purpose)`` (:func:`rng_for`).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np

from ..metrics import METRIC_KEYS, aggregate, evaluate_motion
from .feet import FEET_KEYS, feet_per_frame
from .methods import METHOD, MethodContext, fk
from .retarget import GroundTruth
from .scenes import CAMERA_REGIMES

if TYPE_CHECKING:
    from .runner import BenchConfig

#: every pooled column: the paper's metrics, then the feet and amplitude ones (:mod:`.feet`, issue 21)
ALL_KEYS = METRIC_KEYS + tuple(k for k in FEET_KEYS if k not in METRIC_KEYS)
#: Joints drawn in the dynamics plots (SMPL indices): left ankle and right wrist.
PLOT_JOINTS = (7, 21)
PLOT_JOINT_NAMES = ("left ankle", "right wrist")

#: historic scenes 0/1 (their draws unchanged); the camera regimes of issue 27 (bench.scenes) after them
_SCENE_CODE = {"static": 0, "moving": 1, **{r: 2 + i for i, r in enumerate(CAMERA_REGIMES)}}
_INIT_CODE = {"tram": 0, "gvhmr": 1, "human3r": 2}
_PURPOSE = {"scene": 0, "init": 1, "cues": 2, "camera": 3, "offset": 4, "slam_scale": 5}


def rng_for(seed: int, clip: int, scene: str, init: Optional[str], purpose: str) -> np.random.Generator:
    """The generator of one draw; ``init`` None for draws shared by all inits (scene, cues)."""
    ic = 9 if init is None else _INIT_CODE[init]
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(clip), _SCENE_CODE[scene], ic,
                                                         _PURPOSE[purpose]]))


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
        offset = draw_offset(rng_for(seed, clip, scene.kind, None, "offset"), seq, J0, tuple(offset_m))
        seq = camera_space_offset(seq, offset)
    return seq


def _gt_dict(gt: GroundTruth, scene) -> dict:
    return {"joints_world": gt.joints, "feet_world": gt.feet, "R_w2c": scene.R_w2c, "t_w2c": scene.t_w2c}


def _to_cam(joints, R, t) -> np.ndarray:
    from ..conventions import world_to_camera

    return world_to_camera(joints, np.asarray(R, np.float64), np.asarray(t, np.float64))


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
    return predict_cues(seq, cfg.pva_model, camera=refine_camera(seq), gate=cfg.cue_gate)


def refine_camera(seq):
    """(R_w2c, t_w2c) the benchmark's refinement uses (the default camera policy smooths a camera recovered
    from the roots), or None where it keeps ``seq``'s: a camera-aware PVA-Net predicts in that camera."""
    from ..optim.camera import policy_camera

    return policy_camera(seq, "auto")


def load_pva_predictor():
    """``htd_refine.cues.predict.predict_cues`` or a clear error if this install lacks it."""
    from ..io.npz import InputError

    try:
        from ..cues.predict import predict_cues
    except ImportError as e:
        raise InputError(f"--cues pva needs htd_refine.cues.predict.predict_cues, which this install lacks ({e}); "
                         "use --cues sim") from None
    return predict_cues


@dataclass
class BenchTask:
    """One (clip, scene, camera source, init) of the benchmark: what :func:`run_task` needs."""

    gt: GroundTruth
    clip: int
    scene: str
    init: str
    cfg: BenchConfig
    filter_params: dict  # tuned parameters of this (init, scene/source), by method name
    ranges: Optional[dict]  # the cue PCE ranges (:func:`cue_ranges`)
    body: object
    plot: bool = False
    source: str = "roots"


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


def run_task(task: BenchTask) -> TaskResult:
    """All requested methods of one (clip, scene, camera source, init)."""
    gt, cfg, body, init, kind, clip = task.gt, task.cfg, task.body, task.init, task.scene, task.clip
    scene = make_scene_for(gt, kind, cfg.seed, clip)
    init_seq = simulate_init(gt, scene, init, cfg.seed, clip, body, task.source, cfg.offset_m, cfg.slam_scales)
    g = _gt_dict(gt, scene)
    methods = cfg.methods_for(init, kind)
    cues = make_cues(gt, scene, init_seq, cfg, clip, task.ranges) if any(METHOD[m].refines for m in methods) else None
    fps = gt.fps
    j0, f0 = fk(body, init_seq)
    ctx = MethodContext(body, init_seq, j0, f0, fps, cues, task.filter_params, cfg.iters, cfg.solver)
    per_frame, metrics, seconds, info, plotted = {}, {}, {}, {}, {}
    for m in methods:
        t0 = time.perf_counter()
        out = METHOD[m].run(METHOD[m], ctx)
        pred = out.pred
        if out.info is not None:
            info[m] = out.info
        ev = evaluate_motion(pred, g, fps=fps)
        seconds[m] = time.perf_counter() - t0
        per_frame[m] = {k: np.asarray(ev.per_frame[k], np.float64) for k in METRIC_KEYS}
        per_frame[m].update(feet_per_frame(pred["joints_world"], pred["feet_world"], gt))
        metrics[m] = {k: float(aggregate([per_frame[m][k]])) for k in ALL_KEYS}
        if task.plot and m in ("init", "htd_refine"):
            plotted[m] = _to_cam(pred["joints_world"], pred["R_w2c"], pred["t_w2c"])
    if task.plot and cfg.plots_dir and "init" in plotted:
        _plot_task(task, scene, plotted)
    return TaskResult(clip, kind, init, per_frame, metrics, seconds, info, task.source)


def _plot_task(task: BenchTask, scene, plotted: dict) -> None:
    """The dynamics plot of one task: GT, init and refined joints in the camera frame."""
    from ..viz import plot_dynamics

    gt, init, kind, source = task.gt, task.init, task.scene, task.source
    motions = {"GT": _to_cam(gt.joints, scene.R_w2c, scene.t_w2c), f"init ({init})": plotted["init"]}
    if "htd_refine" in plotted:
        motions["refined (HTD-Refine)"] = plotted["htd_refine"]
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in gt.name)
    plot_dynamics(os.path.join(task.cfg.plots_dir, f"dynamics_{task.clip:03d}_{safe}_{init}_{kind}_{source}.png"),
                  motions, gt.fps, PLOT_JOINTS, PLOT_JOINT_NAMES,
                  title=f"{gt.name}: {init} init, {kind} camera, {source} (camera frame)")


def _worker(task: BenchTask) -> TaskResult:
    import torch

    torch.set_num_threads(1)
    return run_task(task)
