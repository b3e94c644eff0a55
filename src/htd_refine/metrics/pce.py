"""Percentage of Correct Estimates (PCE, supplementary Sec. C).

The dynamic range ``[r_min, r_max]`` comes from a *reference* ground-truth
distribution (the paper pools BEDLAM, RICH and Human3.6M), not from the
sequence being scored. :func:`pce_range` computes it once so that it can be
stored next to whatever produced the predictions (e.g. a PVA-Net
checkpoint) and passed to :func:`pce` unchanged at evaluation time.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["DEFAULT_TAUS", "pce_range", "pce"]

DEFAULT_TAUS: tuple[float, ...] = (0.10, 0.05, 0.01)


def pce_range(reference_values, low_percentile: float = 0.1, high_percentile: float = 99.9) -> tuple[float, float]:
    """Return ``(r_min, r_max)``: the 0.1 / 99.9 percentiles of the reference values.

    Args:
        reference_values: GT values of any shape (e.g. (T, J, 3) camera-frame
            velocities in m/s or accelerations in m/s^2); every component is
            one sample of the distribution D. Non-finite entries are ignored.
        low_percentile, high_percentile: percentiles in [0, 100].

    Returns:
        (r_min, r_max) in the units of the values.
    """
    v = np.asarray(reference_values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("pce_range: no finite reference values")
    r_min, r_max = np.percentile(v, [low_percentile, high_percentile])
    return float(r_min), float(r_max)


def pce(pred, gt, r_min: float, r_max: float, taus: Sequence[float] = DEFAULT_TAUS) -> dict[float, float]:
    """PCE@tau in percent: share of components with ``|pred - gt| < tau (r_max - r_min)``.

    Args:
        pred, gt: arrays of the same shape (per-component velocities or
            accelerations, same units as the range). NaN GT entries are skipped.
        r_min, r_max: the reference range from :func:`pce_range`.
        taus: relative thresholds (paper: 0.10, 0.05, 0.01).

    Returns:
        ``{tau: percent}`` for each tau.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} must have the same shape")
    if not r_max > r_min:
        raise ValueError(f"pce: need r_max > r_min, got ({r_min}, {r_max})")
    valid = np.isfinite(gt)
    # A non-finite prediction is simply wrong, not skipped.
    err = np.where(np.isfinite(pred), np.abs(pred - gt), np.inf)[valid]
    width = r_max - r_min
    n = err.size
    return {float(tau): (float(np.count_nonzero(err < tau * width)) * 100.0 / n if n else float("nan")) for tau in taus}
