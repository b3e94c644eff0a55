"""Evaluation metrics of HTD-Refine (paper Sec. 4 and supp. C); NumPy only.

See ``docs/metrics.md`` for definitions, units, frames and conventions.
"""

from .aggregate import aggregate
from .alignment import Similarity, align, apply_similarity, umeyama
from .keypoints2d import accel_2d, pck
from .motion import foot_sliding, jitter, mpjae, mpjpe, mpjve, pa_mpjpe, rte, to_camera, w_mpjpe, wa_mpjpe
from .pce import DEFAULT_TAUS, pce, pce_range
from .summary import (
    METRIC_KEYS,
    METRIC_UNITS,
    EvalMotion,
    MotionEvaluation,
    compute_motion_metrics,
    evaluate_motion,
)

__all__ = [
    "aggregate",
    "Similarity",
    "align",
    "apply_similarity",
    "umeyama",
    "accel_2d",
    "pck",
    "foot_sliding",
    "jitter",
    "mpjae",
    "mpjpe",
    "mpjve",
    "pa_mpjpe",
    "rte",
    "to_camera",
    "w_mpjpe",
    "wa_mpjpe",
    "DEFAULT_TAUS",
    "pce",
    "pce_range",
    "METRIC_KEYS",
    "METRIC_UNITS",
    "MotionEvaluation",
    "EvalMotion",
    "compute_motion_metrics",
    "evaluate_motion",
]
