"""The one bounding-box rule of PVA-Net, shared by training and inference.

**Rule.** A frame's box is square, centred on the middle of the extent of its confident
(``conf >= BBOX_MIN_CONF``) 2D keypoints, with side ``BBOX_ENLARGE`` × the larger extent;
centre and side are Gaussian-smoothed over ``BBOX_SMOOTH_S`` seconds. Frames with fewer than
two confident keypoints use all finite ones; frames with none take the nearest good frame.

Training (:mod:`htd_refine.bench.pva_data`) and inference (:mod:`htd_refine.cues.predict`)
both call :func:`bbox_from_keypoints` on the detections the network sees. A detector's own
box (GVHMR's ``bbx_xys``) is *not* used at inference: its size and lag differ from this rule
(measured on the two GVHMR demos: ``bbx_xys`` side = 1.42× and 1.46× the keypoint extent, median,
against 1.2× here),
and the network's box-normalized inputs would then be scaled differently from training.
The smoothing width is in seconds so that the box behaves the same at any frame rate.
"""
from __future__ import annotations

import warnings

import numpy as np

from ..core.gauss import gaussian_filter1d_nearest  # scipy.ndimage's, bit for bit, without its import

#: Keypoints below this confidence do not shape the bounding box.
BBOX_MIN_CONF = 0.3
#: Box side = this × the larger extent of the confident keypoints (GVHMR/ViTPose-like crop).
BBOX_ENLARGE = 1.2
#: Temporal Gaussian smoothing (σ) of box centre and size, seconds (3 frames at 30 fps).
BBOX_SMOOTH_S = 0.1


def bbox_from_keypoints(
    kp: np.ndarray,
    conf: np.ndarray,
    fps: float = 30.0,
    min_conf: float = BBOX_MIN_CONF,
    enlarge: float = BBOX_ENLARGE,
    smooth_s: float = BBOX_SMOOTH_S,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame square box from 2D keypoints (T,17,2) px, conf (T,17): centre (T,2) px, side (T,) px.

    See the module docstring for the rule. ``fps`` converts ``smooth_s`` to frames.
    Raises ValueError when no frame has two finite keypoints.
    """
    kp = np.asarray(kp, np.float64)
    conf = np.asarray(conf, np.float64)
    T = kp.shape[0]
    ok = (conf >= min_conf) & np.isfinite(kp).all(-1)
    few = ok.sum(-1) < 2
    ok[few] = np.isfinite(kp[few]).all(-1)
    big = np.where(ok[..., None], kp, np.nan)
    with warnings.catch_warnings():  # all-NaN frames are handled below
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanmin(big, axis=1), np.nanmax(big, axis=1)
    center = 0.5 * (lo + hi)
    side = enlarge * np.max(hi - lo, axis=-1)
    good = np.isfinite(center).all(-1) & np.isfinite(side) & (side > 1.0)
    if not good.any():
        raise ValueError("no frame has two finite keypoints to make a bounding box from")
    idx = np.arange(T)
    src = np.flatnonzero(good)
    near = src[np.clip(np.searchsorted(src, idx), 0, len(src) - 1)]
    center[~good], side[~good] = center[near[~good]], side[near[~good]]
    sigma = smooth_s * float(fps)
    if sigma > 0 and T > 1:
        center = gaussian_filter1d_nearest(center, sigma, axis=0)
        side = gaussian_filter1d_nearest(side, sigma, axis=0)
    return center.astype(np.float32), side.astype(np.float32)


__all__ = ["bbox_from_keypoints", "BBOX_MIN_CONF", "BBOX_ENLARGE", "BBOX_SMOOTH_S"]
