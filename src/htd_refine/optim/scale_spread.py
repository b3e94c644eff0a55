"""The keypoint-size scale's own uncertainty, from its per-frame spread (issue 25, eleventh pass).

:func:`~htd_refine.optim.scale.scale_from_keypoint_size` takes the median over frames of the per-frame ratios
``r = spread(projected init) / spread(keypoints)``. Their scatter says how well the median is determined: the
standard error of the median's log, with the robust σ of ``log r`` (1.4826 × MAD) and the frames' lag-1
autocorrelation ρ (neighbouring frames share the init's slowly varying errors: ``n_eff = n (1 − ρ) / (1 + ρ)``).

What it cannot see (measured on stress seeds 0–19, ``benchmarks/stress_scale_spread.py``): a bias every frame
shares. The wrong scales of short clips come from the init's own depth error, constant over 45 frames; their
standard error is 0.3–4 % where their error is 10–35 %. The benchmark-only trial that declines a scale within
``spread_z`` standard errors of 1 (:class:`~htd_refine.optim.scale_trials.ScaleTrials`) reads it.
"""
from __future__ import annotations

import numpy as np

from ..conventions import project, world_to_camera


def spread_px(uv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-frame weighted mean distance (px) of points (T,N,2) from their weighted centroid."""
    ws = w.sum(1).clip(1e-9)
    c = (uv * w[..., None]).sum(1) / ws[:, None]
    return (np.linalg.norm(uv - c[:, None], axis=-1) * w).sum(1) / ws


def keypoint_size_ratios(Jw: np.ndarray, R: np.ndarray, t: np.ndarray, K: np.ndarray, kp: np.ndarray,
                         conf: np.ndarray, min_conf: float = 0.3, min_points: int = 8) -> tuple[np.ndarray, int]:
    """(per-frame ratios r (n,) of the usable frames, number of frames with ``min_points`` confident keypoints).

    Jw (T,17,3) m world COCO-17 of the init; R (T,3,3), t (T,3) world→camera; K (T,3,3) px; kp (T,17,2) px;
    conf (T,17). A keypoint counts when finite, at confidence ``min_conf`` or more, in front of the camera."""
    Jc = world_to_camera(Jw, R, t)
    ok = np.isfinite(kp).all(-1) & np.isfinite(conf) & (conf >= min_conf) & (Jc[..., 2] > 0.1)
    uv = project(Jc, K, 0.1, near="unit", full_k=True)
    w = np.where(ok, np.nan_to_num(conf), 0.0)
    good = ok.sum(1) >= min_points
    if not good.any():
        return np.zeros(0), 0
    kp0 = np.where(ok[..., None], kp, 0.0)
    r = spread_px(uv[good], w[good]) / spread_px(kp0[good], w[good]).clip(1e-6)
    return r[np.isfinite(r) & (r > 0)], int(good.sum())


def log_median_se(r: np.ndarray) -> dict:
    """``{"n", "mad_sigma", "rho", "n_eff", "se_log"}`` of per-frame ratios r (module docstring); ``{"n"}`` only
    with fewer than 3."""
    n = int(np.asarray(r).size)
    if n < 3:
        return {"n": n}
    lr = np.log(np.asarray(r, np.float64))
    sig = 1.4826 * float(np.median(np.abs(lr - np.median(lr))))
    x = lr - lr.mean()
    rho = float((x[1:] * x[:-1]).sum() / max(float((x * x).sum()), 1e-12))
    rc = min(max(rho, 0.0), 0.95)
    neff = n * (1.0 - rc) / (1.0 + rc)
    return {"n": n, "mad_sigma": sig, "rho": rho, "n_eff": neff, "se_log": 1.2533 * sig / np.sqrt(max(neff, 1.0))}


def decline_within_spread(res, coco17, d: dict, cues, fps: float, z: float):
    """``res`` (a :class:`~htd_refine.optim.scale.ScaleResult`) with its scale declined where the clip is shorter
    than ``SCALE_LONG_CLIP_S``, the scale came from keypoint size (alone or with image motion) and
    |log s| < ``z`` × the standard error of the median's log (:func:`log_median_se`); the figures go into its
    evidence (``spread``) either way. coco17 (T,17,3) m world joints of the init; ``d``: the sequence's tensors
    (``R_w2c``, ``t_w2c``, ``K``)."""
    from .scale_guard import SCALE_LONG_CLIP_S

    if res.scale == 1.0 or not res.method.startswith("keypoint size") or coco17.shape[0] / fps >= SCALE_LONG_CLIP_S:
        return res
    R, t, K = (d[k].detach().cpu().double().numpy() for k in ("R_w2c", "t_w2c", "K"))
    K = np.broadcast_to(K, (len(R), 3, 3)) if K.ndim == 2 else K
    kp = np.asarray(cues.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if cues.kp2d_conf is None else np.asarray(cues.kp2d_conf, np.float64)
    st = log_median_se(keypoint_size_ratios(coco17.detach().cpu().double().numpy(), R, t, K, kp, conf)[0])
    se = st.get("se_log", float("inf"))
    zs = abs(float(np.log(res.scale))) / max(se, 1e-12)
    res.evidence = {**res.evidence, "spread": {**st, "z": zs}}
    if zs < z:
        res.evidence["spread_declined"] = True
        res.reason = f"declined: x{res.scale:.3f} is {zs:.1f} standard errors of its per-frame spread from 1 (< {z:g})"
        res.scale = 1.0
    return res


__all__ = ["decline_within_spread", "keypoint_size_ratios", "log_median_se", "spread_px"]
