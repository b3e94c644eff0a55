"""2D keypoint metrics in image pixels (full-image pixel frame, x right, y down)."""

from __future__ import annotations

import numpy as np

__all__ = ["pck", "accel_2d"]


def _pair2d(pred, gt) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.ndim != 3 or pred.shape[-1] != 2 or pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} must both be (T, K, 2)")
    return pred, gt


def _valid(mask, shape: tuple[int, int], min_conf: float) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(mask)
    if mask.shape != shape:
        raise ValueError(f"mask must be shaped {shape}, got {mask.shape}")
    # Booleans are visibility flags; numbers are confidences thresholded at min_conf.
    return mask if mask.dtype == bool else mask.astype(np.float64) > min_conf


def pck(pred, gt, threshold_px: float = 10.0, mask=None, min_conf: float = 0.0, per_frame: bool = False):
    """Percentage of correct keypoints: share of keypoints with error <= ``threshold_px``.

    The paper reports PCK@10 px and PCK@5 px.

    Args:
        pred, gt: (T, K, 2) keypoints in pixels.
        threshold_px: distance threshold in pixels (inclusive).
        mask: optional (T, K) visibility (bool) or confidence (float; valid
            when ``> min_conf``); invalid keypoints are not counted.
        min_conf: confidence threshold used when ``mask`` is not boolean.
        per_frame: return a (T, K) array of 100 (correct) / 0 (wrong) /
            NaN (masked), whose pooled nan-mean is the PCK.

    Returns:
        float percent (NaN if no valid keypoint), or (T, K) array.
    """
    pred, gt = _pair2d(pred, gt)
    valid = _valid(mask, pred.shape[:2], min_conf)
    hit = np.linalg.norm(pred - gt, axis=-1) <= threshold_px
    values = np.where(valid, hit * 100.0, np.nan)
    if per_frame:
        return values
    return float(np.nanmean(values)) if valid.any() else float("nan")


def accel_2d(pred, gt, mask=None, min_conf: float = 0.0, per_frame: bool = False):
    """2D acceleration error in px/frame^2 (no fps scaling).

    Mean over keypoints and frames of ``|| dd(pred)[t] - dd(gt)[t] ||_2`` with
    the second difference ``dd(x)[t] = x[t+1] - 2 x[t] + x[t-1]``. A keypoint
    counts at t only if it is valid at t-1, t and t+1.

    Args:
        pred, gt: (T, K, 2) keypoints in pixels, T >= 3.
        mask: optional (T, K) visibility / confidence, as in :func:`pck`.
        min_conf: confidence threshold used when ``mask`` is not boolean.
        per_frame: return the (T-2, K) errors with NaN where invalid.

    Returns:
        float px/frame^2 (NaN if nothing valid), or (T-2, K) array.
    """
    pred, gt = _pair2d(pred, gt)
    if pred.shape[0] < 3:
        raise ValueError(f"accel_2d needs at least 3 frames, got {pred.shape[0]}")
    valid = _valid(mask, pred.shape[:2], min_conf)
    e = pred - gt
    da = e[2:] - 2.0 * e[1:-1] + e[:-2]
    ok = valid[2:] & valid[1:-1] & valid[:-2]
    values = np.where(ok, np.linalg.norm(da, axis=-1), np.nan)
    if per_frame:
        return values
    return float(np.nanmean(values)) if ok.any() else float("nan")
