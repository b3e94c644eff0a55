"""Resampling PVA-Net's inputs and outputs between the input's frame rate and the network's (times in s)."""
from __future__ import annotations

import numpy as np


def _resample_rotations(R: np.ndarray, t_src: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Rotation matrices (T,3,3) at t_src → t_dst: linear blend projected back onto SO(3)."""
    from scipy.spatial.transform import Rotation

    M = _resample(np.asarray(R, np.float64), t_src, t_dst)
    u, _, vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., -1] *= d[..., None]
    return Rotation.from_matrix(u @ vt).as_matrix()


def _resample(x: np.ndarray, t_src: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Linear interpolation along axis 0 from times t_src to t_dst (clamped at the ends)."""
    i = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    w = np.clip((t_dst - t_src[i]) / (t_src[i + 1] - t_src[i]), 0.0, 1.0).reshape(-1, *([1] * (x.ndim - 1)))
    return (1 - w) * x[i] + w * x[i + 1]


def _resample_missing(missing: np.ndarray, t_src: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Missing (T,J) bool at t_src → t_dst: missing where either neighbour is (exact times keep theirs)."""
    i = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    exact = np.isclose(t_dst, t_src[i])[:, None]
    return np.where(exact, missing[i], missing[i] | missing[i + 1])
