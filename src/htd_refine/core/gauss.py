"""``scipy.ndimage.gaussian_filter1d(x, sigma, axis, mode="nearest")`` in NumPy, the same arithmetic.

``import scipy.ndimage`` costs 0.1–0.6 s of start-up (SciPy's array-API layer; issue 22) where the refine path
smooths a few (T, 2) arrays. SciPy's ``correlate1d`` on a symmetric kernel computes, per output sample,
``x[i]·w[0] + Σ_{j=r..1} (x[i−j] + x[i+j])·w[j]`` in float64 (w the normalised ``exp(−x²/2σ²)`` over
``|x| ≤ r = int(4σ + 0.5)``, the edge value repeated past the ends); this does the same operations in the
same order, so the result is the same to the bit (tests/core/test_gauss.py).
"""
from __future__ import annotations

import numpy as np


def gaussian_kernel(sigma: float, truncate: float = 4.0) -> np.ndarray:
    """The normalised kernel (2r+1,), r = int(truncate·sigma + 0.5), as SciPy builds it."""
    r = int(truncate * float(sigma) + 0.5)
    x = np.arange(-r, r + 1)
    phi = np.exp(-0.5 / (float(sigma) * float(sigma)) * x ** 2)
    return phi / phi.sum()


def gaussian_filter1d_nearest(x, sigma: float, axis: int = 0, truncate: float = 4.0) -> np.ndarray:
    """Gaussian smoothing of ``x`` along ``axis`` (sigma in samples), edges extended by their value; float64."""
    a = np.moveaxis(np.asarray(x, np.float64), axis, 0)
    w = gaussian_kernel(sigma, truncate)
    r = (len(w) - 1) // 2
    if r == 0 or a.shape[0] == 0:
        return np.moveaxis(a * w[0], 0, axis)
    p = np.concatenate((np.repeat(a[:1], r, 0), a, np.repeat(a[-1:], r, 0)))
    n = a.shape[0]
    out = p[r:r + n] * w[r]
    for j in range(r, 0, -1):
        out += (p[r - j:r - j + n] + p[r + j:r + j + n]) * w[r - j]
    return np.moveaxis(out, 0, axis)
