"""Least-squares point-set alignment (Umeyama 1991), shared by every metric.

All metrics that align a prediction onto the ground truth (WA-MPJPE,
W-MPJPE, RTE, PA-MPJPE) call :func:`umeyama` so that there is exactly one
implementation of the similarity fit in the package.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Similarity", "umeyama", "apply_similarity", "align"]

# Below this source variance the scale is undefined (all points coincide);
# we then fall back to scale 1 instead of dividing by ~0.
_VAR_EPS = 1e-12


class Similarity(NamedTuple):
    """Similarity transform ``y = scale * R @ x + t``, batched over leading dims.

    Attributes:
        scale: (...,) dimensionless scale factor (1 for a rigid fit).
        R: (..., D, D) proper rotation matrix (det = +1).
        t: (..., D) translation, in the units of the target points.
    """

    scale: np.ndarray
    R: np.ndarray
    t: np.ndarray


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> Similarity:
    """Fit the similarity (or rigid) transform mapping ``src`` onto ``dst``.

    Minimises ``sum_i || dst_i - (s R src_i + t) ||^2`` in closed form
    (Umeyama, TPAMI 1991), with the reflection correction so that ``R`` is
    always a proper rotation.

    Args:
        src: (..., N, D) source points (e.g. predicted joints, metres).
        dst: (..., N, D) target points in the same units (e.g. GT joints).
            Leading dimensions are a batch: one independent fit per entry.
        with_scale: fit the scale ``s``; if False, ``s = 1`` (rigid fit).

    Returns:
        :class:`Similarity` with ``scale`` (...,), ``R`` (..., D, D), ``t`` (..., D).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim < 2:
        raise ValueError(f"umeyama: src {src.shape} and dst {dst.shape} must match and be (..., N, D)")
    n, d = src.shape[-2:]

    mu_src = src.mean(axis=-2)
    mu_dst = dst.mean(axis=-2)
    xc = src - mu_src[..., None, :]
    yc = dst - mu_dst[..., None, :]

    cov = np.einsum("...ni,...nj->...ij", yc, xc) / n  # (..., D, D) = E[y x^T]
    u, sig, vt = np.linalg.svd(cov)
    # Flip the last singular direction when U V^T would be a reflection.
    sign = np.sign(np.linalg.det(u) * np.linalg.det(vt))
    sign = np.where(sign == 0, 1.0, sign)
    diag = np.ones(src.shape[:-2] + (d,))
    diag[..., -1] = sign
    rot = u @ (diag[..., :, None] * vt)

    if with_scale:
        var_src = (xc**2).sum(axis=(-2, -1)) / n
        trace = (sig * diag).sum(axis=-1)
        safe = var_src > _VAR_EPS
        scale = np.where(safe, trace / np.where(safe, var_src, 1.0), 1.0)
    else:
        scale = np.ones(src.shape[:-2])

    t = mu_dst - scale[..., None] * np.einsum("...ij,...j->...i", rot, mu_src)
    return Similarity(scale=np.asarray(scale, dtype=np.float64), R=rot, t=t)


def apply_similarity(points: np.ndarray, sim: Similarity) -> np.ndarray:
    """Apply ``sim`` to points (..., N, D); ``sim`` batch dims must broadcast to ``...``."""
    points = np.asarray(points, dtype=np.float64)
    rotated = np.einsum("...ij,...nj->...ni", sim.R, points)
    return sim.scale[..., None, None] * rotated + sim.t[..., None, :]


def align(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> np.ndarray:
    """Return ``src`` (..., N, D) aligned onto ``dst`` by its own least-squares fit."""
    return apply_similarity(src, umeyama(src, dst, with_scale=with_scale))
