"""Input-side evidence on PVA-Net's acceleration cue, per joint-frame (issue 27, round 5).

Why: the remaining losses of the full method against keypoints only are all the acceleration cue's, on
hand-held cameras, in single clips; a per-sequence weight cannot tell the frames where the cue is wrong.
Nothing here uses the truth: only the cue itself, the init and the camera the optimiser refines with.
"""
from __future__ import annotations

import numpy as np


def vel_acc_inconsistency(vel: np.ndarray, acc: np.ndarray, fps: float) -> np.ndarray:
    """(T,J) m/s²: ``‖A_t − (V_{t+1} − V_t)·fps‖`` — the cue's acceleration against the change of its own
    velocity (``V_t`` a backward difference, ``A_t`` a central one: equal for any one motion); NaN at frames
    0 and T−1 and wherever either cue is undefined."""
    V, A = np.asarray(vel, np.float64), np.asarray(acc, np.float64)
    out = np.full(A.shape[:2], np.nan)
    if len(A) > 2:
        out[1:-1] = np.linalg.norm(A[1:-1] - (V[2:] - V[1:-1]) * fps, axis=-1)
    return out


#: m/s²: the vel/acc disagreement beyond :data:`INCONS_FREE` at which a joint-frame's acceleration weight is halved
#: (:func:`consistency_weight`). Read off seeds 0/1 of the CMU 131 regime table (benchmarks/pva_acc_diag.py; 2, 3,
#: 4 and 8 tried: 4 best for the Human3R-like inits, within 0.03 of the best for the others).
INCONS_SCALE = 4.0
#: m/s²: the disagreement that costs nothing. Why: the real GVHMR demos' cues disagree by at most ~2 m/s² on 99 % of
#: their joint-frames (median 0.3; the benchmark's clips: median 1.8, 99 % 20-35), and weighting those frames down
#: anyway raised their refined jitter by 1-2.5 % (gvhmr_real.py, 2.44 -> 2.50 and 2.14 -> 2.17).
INCONS_FREE = 2.0
#: Floor of the weight (as the gates': a cue is down-weighted, never switched off).
MIN_WEIGHT = 0.05


def consistency_weight(vel: np.ndarray, acc: np.ndarray, fps: float, scale: float = INCONS_SCALE,
                       free: float = INCONS_FREE) -> np.ndarray:
    """(T,J) float32 in [:data:`MIN_WEIGHT`, 1]: ``1 / (1 + (max(0, d − free)/scale)²)`` of the cue's own vel/acc
    disagreement ``d`` (:func:`vel_acc_inconsistency`, m/s²), 1 where it is undefined. Why: the network predicts V
    and A by separate heads; where they describe two different motions at least one is wrong, and the
    acceleration — a second difference, fps² times the position error — is the one with the larger error (its
    inverse-variance weight falls with ``d²``). Measured (docs/pva.md, round 5): the frames where the acceleration
    cue costs the full method against keypoints only are short high-acceleration events whose cue error is
    30-60 m/s² and whose ``d`` is 14-21 m/s² (the clip's median 2)."""
    d = np.nan_to_num(vel_acc_inconsistency(vel, acc, fps), nan=0.0)
    x = np.maximum(d - float(free), 0.0) / float(scale)
    return np.clip(1.0 / (1.0 + x**2), MIN_WEIGHT, 1.0).astype(np.float32)


def image_acceleration(X: np.ndarray, V: np.ndarray, A: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(T,J,2) px/s²: the image acceleration of camera-space points ``X`` (T,J,3) m moving with velocity ``V``
    (m/s) and acceleration ``A`` (m/s²), under intrinsics ``K`` (T,3,3) or (3,3): the second time derivative
    of ``f·x/z``, ``f[(ẍz − xz̈)/z² − 2ż(ẋz − xż)/z³]``."""
    K = np.broadcast_to(np.asarray(K, np.float64), (len(X), 3, 3))
    f = np.stack((K[:, 0, 0], K[:, 1, 1]), -1)[:, None]
    z = np.maximum(X[..., 2:3], 0.1)
    x, v, a = X[..., :2], V[..., :2], A[..., :2]
    vz, az = V[..., 2:3], A[..., 2:3]
    return f * ((a * z - x * az) / z**2 - 2 * vz * (v * z - x * vz) / z**3)


def image_acc_residual(kp2d, kp2d_conf, K, X, V, A, fps: float, sigma_frames: float = 2.0,
                       min_conf: float = 0.3) -> np.ndarray:
    """(T,J) m/s² at the person: how far the image acceleration that (``V``, ``A``) predicts at the init's
    camera-space joints ``X`` (T,J,3) m is from the detections' own second difference ``kp2d`` (T,J,2) px,
    both low-passed alike (Gaussian σ = ``sigma_frames``: the detector's white error would swamp it),
    divided by ``f/z`` (px per m). NaN where a detection of the three frames is below ``min_conf`` or the
    cue is undefined. The keypoints see the camera's shake exactly, so a cue that misses its share shows
    here."""
    from ..core.gauss import gaussian_filter1d_nearest

    X, V, A = (np.asarray(a, np.float64) for a in (X, V, A))
    kp = np.asarray(kp2d, np.float64)[..., :2]
    T, J = kp.shape[:2]
    conf = np.ones((T, J)) if kp2d_conf is None else np.asarray(kp2d_conf, np.float64)
    obs = np.zeros_like(kp)
    obs[1:-1] = (kp[2:] - 2 * kp[1:-1] + kp[:-2]) * fps**2
    ok = np.zeros((T, J), bool)
    ok[1:-1] = np.minimum(np.minimum(conf[2:], conf[1:-1]), conf[:-2]) >= min_conf
    pred = image_acceleration(X, np.nan_to_num(V), np.nan_to_num(A), K)
    ok &= np.isfinite(A).all(-1) & np.isfinite(obs).all(-1)
    r = np.where(ok[..., None], obs - pred, 0.0)
    w = ok.astype(np.float64)[..., None]
    rs = gaussian_filter1d_nearest(r, sigma_frames, axis=0)
    ws = gaussian_filter1d_nearest(w, sigma_frames, axis=0)
    Kb = np.broadcast_to(np.asarray(K, np.float64), (T, 3, 3))
    px_per_m = 0.5 * (Kb[:, 0, 0] + Kb[:, 1, 1])[:, None] / np.maximum(X[..., 2], 0.1)
    out = np.linalg.norm(rs / np.maximum(ws, 1e-6), axis=-1) / px_per_m
    return np.where(ok & (ws[..., 0] > 0.3), out, np.nan)


__all__ = ["vel_acc_inconsistency", "consistency_weight", "image_acceleration", "image_acc_residual", "INCONS_SCALE",
           "INCONS_FREE"]
