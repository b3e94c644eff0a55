"""The init's roughness, one number per sequence (issue 27): the gates and the error model read it.

Why a module of its own: :mod:`htd_refine.cues.gate` and :mod:`htd_refine.cues.error_model` both need it, and the
gate uses the error model (no import cycle).
"""
from __future__ import annotations

import numpy as np


def init_roughness(joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float) -> float:
    """m/s² RMS per joint vector of the init's high-passed acceleration (second difference minus its Gaussian
    low-pass, σ = 2 frames), the smaller of camera space and world space (so the camera's own shake, which leaks
    into one or the other, does not count)."""
    from ..core.gauss import gaussian_filter1d_nearest  # scipy.ndimage's, bit for bit, without its import (issue 22)

    X, R, t = (np.asarray(a, np.float64) for a in (joints_cam, R_w2c, t_w2c))
    if len(X) < 5:
        return 0.0
    Jw = np.einsum("tji,tnj->tni", R, X - t[:, None])

    def hp(x):
        a = (x[2:] - 2 * x[1:-1] + x[:-2]) * fps**2
        r = a - gaussian_filter1d_nearest(a, 2.0, axis=0)
        return float(np.sqrt(np.mean(np.sum(r**2, -1))))

    return min(hp(X), hp(Jw))


__all__ = ["init_roughness"]
