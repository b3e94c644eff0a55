"""One-call evaluation of a predicted motion against GT (the paper's table columns)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .motion import foot_sliding, jitter, mpjae, mpjve, pa_mpjpe, rte, to_camera, w_mpjpe, wa_mpjpe

__all__ = ["METRIC_KEYS", "METRIC_UNITS", "EvalMotion", "MotionEvaluation", "evaluate_motion", "compute_motion_metrics"]

#: Keys of :func:`compute_motion_metrics`, in the paper's column order.
METRIC_KEYS: tuple[str, ...] = ("jitter", "fs", "mpjve", "mpjae", "wa_mpjpe", "w_mpjpe", "rte", "pa_mpjpe")
METRIC_UNITS: dict[str, str] = {
    "jitter": "10 m/s^3",
    "fs": "mm",
    "mpjve": "m/s",
    "mpjae": "m/s^2",
    "wa_mpjpe": "mm",
    "w_mpjpe": "mm",
    "rte": "%",
    "pa_mpjpe": "mm",
}


@dataclass(frozen=True)
class EvalMotion:
    """A motion to evaluate. World frame y-up, metres.

    Attributes:
        joints_world: (T, J, 3) joints in the world frame.
        feet_world: (T, 4, 3) left toe, left heel, right toe, right heel, or None.
        R_w2c: (T, 3, 3) world-to-camera rotations, or None.
        t_w2c: (T, 3) world-to-camera translations (metres), or None.
    """

    joints_world: np.ndarray
    feet_world: np.ndarray | None = None
    R_w2c: np.ndarray | None = None
    t_w2c: np.ndarray | None = None


@dataclass(frozen=True)
class MotionEvaluation:
    """Scalar metrics (keys :data:`METRIC_KEYS`), their per-frame values, and notes."""

    metrics: dict[str, float]
    per_frame: dict[str, np.ndarray]
    notes: tuple[str, ...] = field(default_factory=tuple)


def _field(seq: Any, name: str):
    if isinstance(seq, Mapping):
        value = seq.get(name)
    else:
        value = getattr(seq, name, None)
    return None if value is None else np.asarray(value, dtype=np.float64)


def _camera(seq: Any) -> tuple[np.ndarray, np.ndarray] | None:
    R, t = _field(seq, "R_w2c"), _field(seq, "t_w2c")
    if R is None or t is None:
        return None
    return R, t


def evaluate_motion(pred: Any, gt: Any, fps: float = 30.0, hip_indices: Sequence[int] = (1, 2)) -> MotionEvaluation:
    """Compute all motion metrics of the paper's tables, with per-frame values.

    World-frame metrics: jitter (prediction only), FS, WA-MPJPE, W-MPJPE, RTE.
    Camera-frame metrics: MPJVE, MPJAE, PA-MPJPE; each side is moved to the
    camera with its own ``R_w2c``/``t_w2c``; if only one side has a camera,
    that camera is used for both; if neither has one, these three metrics
    are computed on world coordinates and a note says so.

    Args:
        pred, gt: mappings or :class:`EvalMotion`-like objects with
            ``joints_world`` (T, J, 3) and optional ``feet_world`` (T, 4, 3),
            ``R_w2c`` (T, 3, 3), ``t_w2c`` (T, 3).
        fps: frames per second.
        hip_indices: left/right hip indices for PA-MPJPE centring (SMPL: (1, 2)).

    Returns:
        :class:`MotionEvaluation`. ``fs`` is NaN when a side lacks ``feet_world``.
    """
    pj, gj = _field(pred, "joints_world"), _field(gt, "joints_world")
    if pj is None or gj is None:
        raise ValueError("pred and gt both need 'joints_world'")
    notes: list[str] = []
    per_frame: dict[str, np.ndarray] = {}

    per_frame["jitter"] = jitter(pj, fps, per_frame=True)

    pf, gf = _field(pred, "feet_world"), _field(gt, "feet_world")
    if pf is None or gf is None:
        per_frame["fs"] = np.full(0, np.nan)
        missing = [side for side, f in (("pred", pf), ("gt", gf)) if f is None]
        notes.append("fs is NaN: feet_world missing from " + " and ".join(missing))
    else:
        per_frame["fs"] = foot_sliding(pf, gf, per_frame=True)

    cam_p, cam_g = _camera(pred), _camera(gt)
    if cam_p is None and cam_g is None:
        pc, gc = pj, gj
        notes.append("no camera (R_w2c, t_w2c) given: mpjve, mpjae, pa_mpjpe computed in the world frame")
    else:
        cam_p = cam_p or cam_g
        cam_g = cam_g or cam_p
        if _camera(pred) is None or _camera(gt) is None:
            notes.append("camera given on one side only: used for both pred and gt")
        pc, gc = to_camera(pj, *cam_p), to_camera(gj, *cam_g)

    per_frame["mpjve"] = mpjve(pc, gc, fps, per_frame=True)
    per_frame["mpjae"] = mpjae(pc, gc, fps, per_frame=True)
    per_frame["wa_mpjpe"] = wa_mpjpe(pj, gj, per_frame=True)
    per_frame["w_mpjpe"] = w_mpjpe(pj, gj, per_frame=True)
    per_frame["rte"] = rte(pj, gj, per_frame=True)
    per_frame["pa_mpjpe"] = pa_mpjpe(pc, gc, hip_indices=hip_indices, per_frame=True)

    metrics = {}
    for key in METRIC_KEYS:
        v = per_frame[key]
        metrics[key] = float(np.nanmean(v)) if v.size and not np.all(np.isnan(v)) else float("nan")
    return MotionEvaluation(metrics=metrics, per_frame=per_frame, notes=tuple(notes))


def compute_motion_metrics(pred: Any, gt: Any, fps: float = 30.0,
                           hip_indices: Sequence[int] = (1, 2)) -> dict[str, float]:
    """Scalar metrics dict with exactly the keys :data:`METRIC_KEYS` (see :func:`evaluate_motion`)."""
    return evaluate_motion(pred, gt, fps=fps, hip_indices=hip_indices).metrics
