"""Scenarios that break starts (issue 25): camera-space offsets between init and keypoints, wide SLAM scales.

* :func:`camera_space_offset`: the init's whole body moved by a constant camera-space vector δ
  (``|δ|`` ~ U(offset range), random direction, depth kept ≥ ``MIN_DEPTH_M``) in the camera it carries:
  what a depth or position bias of the in-camera root, another method's camera (``--camera``) or a
  SLAM camera with a wrong origin leave. The world motion moves with it, the keypoints do not.
* :func:`slam_errors`: the SLAM camera source with its layout scale drawn log-uniformly from a range
  (``bench --slam-scales 0.5,2``), instead of the default U(0.7, 1.3).

Short clips are ``bench --max-frames 60`` (or less): the central frames of each clip.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..conventions import world_to_camera
from ..sequence import MotionSequence

MIN_DEPTH_M = 1.0


def draw_offset(rng: np.random.Generator, seq: MotionSequence, J0, offset_range: tuple[float, float]) -> np.ndarray:
    """A camera-space offset (3,) m: magnitude U(offset_range), random direction, shortened so the pelvis stays ≥ 1 m
    deep."""
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    m = float(rng.uniform(*offset_range))
    R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
    pel = world_to_camera(np.asarray(seq.transl, np.float64) + np.asarray(J0, np.float64), R, t)
    zmin = float(pel[:, 2].min())
    if d[2] < 0 and zmin + m * d[2] < MIN_DEPTH_M:  # keep the body in front of the camera
        m = max(0.0, (zmin - MIN_DEPTH_M) / -d[2])
    return d * m


def camera_space_offset(seq: MotionSequence, offset: np.ndarray) -> MotionSequence:
    """The sequence with every point moved by ``offset`` (3,) m in each frame's camera (its own camera kept)."""
    R = np.asarray(seq.R_w2c, np.float64)
    moved = np.asarray(seq.transl, np.float64) + np.einsum("tji,j->ti", R, np.asarray(offset, np.float64))
    return seq.replace(
        transl=moved.astype(np.asarray(seq.transl).dtype),
        meta={**seq.meta, "camera_space_offset_m": [float(x) for x in offset]},
    )


def slam_errors(scale_range: Optional[tuple[float, float]], rng: Optional[np.random.Generator] = None):
    """SLAM camera errors with the layout scale range given (None: the default), and the scale to force (log-uniform
    draw)."""
    from .simulate import SlamCameraErrors

    if scale_range is None:
        return SlamCameraErrors(), None
    lo, hi = float(scale_range[0]), float(scale_range[1])
    s = None if rng is None else float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    return SlamCameraErrors(scale_range=(lo, hi)), s
