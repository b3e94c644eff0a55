"""The keypoints' own evidence that a foot is planted (issue 21, round 4): the soft contact term's p is cut where
the ankle keypoint moves in the image more than a static world point would.

A planted foot is a static world point X. Between frames t−1 and t its image moves only by the camera's motion:
``d̂_t = π(K_t (R_t X + t_t)) − π(K_{t−1} (R_{t−1} X + t_{t−1}))`` (px), X the init's ankle at t−1. The keypoint
moves by ``d_t = u_t − u_{t−1}``. The residual ``r_t = d_t − d̂_t`` (px per frame) is low-passed over time with a
confidence-weighted Gaussian (σ frames, as the contact speeds are: the keypoints' per-frame noise averages out, a
moving foot's image motion, which keeps its direction, does not) and divided by its standard deviation under pure
keypoint noise: ``z_t = ‖r̄_t‖ / (s · c̄/c_t · √Σh²)``, with s the keypoint's noise (px; a robust estimate from
its second differences, at least ``min_noise_px``), c_t its confidence (c̄ the sequence's median: a less confident
keypoint is noisier, so its motion is weaker evidence) and h the filter ``Gaussian ∘ first difference``.

z ≲ 2 is what a planted foot gives; a foot the keypoint clearly moves has z ≫ 3. The evidence factor of a foot
is ``soft_below(z; z₀)`` (:func:`soft_below`: 1 below z₀/2, 0 above 1.5 z₀), applied to both of its
points (toe, heel: COCO-17 has only the ankle). Frames whose keypoint confidence is below ``min_conf`` at t or t−1
(occluded, out of view) carry no evidence (factor 1: the term is most useful where the keypoints say nothing).
"""
from __future__ import annotations

import numpy as np

#: COCO-17 indices of the left / right ankle keypoints
ANKLES = (15, 16)


def soft_below(x: np.ndarray, half: float) -> np.ndarray:
    """1 below ``half/2``, 0 above ``1.5·half``, ½ at ``half``, a smoothstep (C¹) between: soft, but a fast foot or a
    foot far above the ground gets exactly nothing (a long tail, e.g. ``1/(1 + (x/half)⁴)``, gave a swinging foot at
    1 m/s a weight of 80 × the velocity cue's at w_c = 10⁴)."""
    u = np.clip((1.5 * half - x) / half, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _filter_gain(sigma: float) -> float:
    """√Σh² of h = Gaussian(σ) ∘ first difference: the std of the filtered residual of unit white noise."""
    if sigma <= 0:
        return float(np.sqrt(2.0))
    r = int(np.ceil(3 * sigma))
    g = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    g /= g.sum()
    h = np.convolve(g, [1.0, -1.0])
    return float(np.sqrt((h * h).sum()))


def keypoint_noise_px(kp: np.ndarray, ok: np.ndarray, min_noise_px: float = 0.5) -> np.ndarray:
    """(J,) a robust per-keypoint noise std (px) from its second differences, kp (T,J,2), ok (T,J) bool:
    ``1.4826 · median|Δ²u| / √6`` per axis, averaged over the axes (the median keeps most real motion out: a
    foot is still for most of a clip)."""
    d2 = kp[2:] - 2 * kp[1:-1] + kp[:-2]  # (T−2,J,2)
    good = ok[2:] & ok[1:-1] & ok[:-2]
    out = np.full(kp.shape[1], min_noise_px)
    for j in range(kp.shape[1]):
        if good[:, j].sum() >= 5:
            mad = np.median(np.abs(d2[good[:, j], j]), axis=0).mean()
            out[j] = max(min_noise_px, 1.4826 * mad / np.sqrt(6.0))
    return out


def keypoint_motion_z(kp2d, conf, ankles_world, R_w2c, t_w2c, K, sigma: float = 1.5, min_conf: float = 0.3,
                      min_noise_px: float = 0.5, planted=None) -> np.ndarray:
    """(T,2) z of the left / right ankle keypoint's image motion against a static world point's (module docstring);
    frame 0 copies frame 1; NaN where there is no evidence (confidence below ``min_conf``).

    kp2d (T,17,2) px, conf (T,17), ankles_world (T,2,3) m (the init's), R_w2c (T,3,3), t_w2c (T,3), K (T,3,3) or
    (3,3). ``planted`` (T,2) bool (the init's planted frames per foot): the noise scale is then the filtered
    residual's own robust scale there (Rayleigh: median ‖r̄‖ / 1.1774, confidence-normalised; at least the white
    model's), which also covers a keypoint's temporally correlated error (a detector's errors are not white)."""
    # imported here: energy_contact (imported with RefineConfig) imports this module for soft_below
    from ..conventions import project, world_to_camera
    from .ground import _gauss

    kp = np.asarray(kp2d, np.float64)[:, ANKLES]
    c = np.asarray(conf, np.float64)[:, ANKLES]
    X = np.asarray(ankles_world, np.float64)
    R, t = np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64)
    K = np.asarray(K, np.float64)
    T = kp.shape[0]
    if T < 2:
        return np.full((T, 2), np.nan)
    Kt = np.broadcast_to(K, (T, 3, 3)) if K.ndim == 2 else K
    a = project(world_to_camera(X[:-1], R[:-1], t[:-1]), Kt[:-1])  # X_{t−1} seen by camera t−1
    b = project(world_to_camera(X[:-1], R[1:], t[1:]), Kt[1:])  # ... and by camera t
    ok = (c >= min_conf) & np.isfinite(kp).all(-1)
    r = (kp[1:] - kp[:-1]) - (b - a)  # (T−1,2,2)
    w = (ok[1:] & ok[:-1]).astype(np.float64) * np.minimum(c[1:], c[:-1])
    r = np.where(w[..., None] > 0, r, 0.0)
    num = _gauss((w[..., None] * r).reshape(T - 1, 4), sigma).reshape(T - 1, 2, 2)
    den = _gauss(w, sigma)
    with np.errstate(invalid="ignore", divide="ignore"):
        rbar = np.linalg.norm(num, axis=-1) / den
        s = keypoint_noise_px(kp, ok, min_noise_px)
        cmed = np.array([np.median(c[ok[:, j], j]) if ok[:, j].any() else 1.0 for j in range(2)])
        cw = np.maximum(den, 1e-9) / np.maximum(_gauss(np.ones_like(w), sigma), 1e-9)  # the mean confidence used
        z = rbar / (s * cmed / np.maximum(cw, 1e-3) * _filter_gain(sigma))
    z = np.where(w > 0, z, np.nan)
    if planted is not None:
        pl = np.asarray(planted, bool)[1:] & np.isfinite(z)
        for j in range(2):
            if pl[:, j].sum() >= 10:
                z[:, j] /= max(1.0, float(np.median(z[pl[:, j], j])) / 1.1774)
    return np.concatenate((z[:1], z), 0)


def evidence_factor(z: np.ndarray, z0: float) -> np.ndarray:
    """(T,4) factor of the foot points (left toe, left heel, right toe, right heel) from the ankles' z (T,2):
    ``soft_below(z; z₀)``, 1 where z is NaN (no evidence)."""
    f = np.where(np.isfinite(z), soft_below(np.nan_to_num(z, nan=0.0), z0), 1.0)
    return np.repeat(f, 2, axis=1)


def apply_evidence(p: np.ndarray, ankles_world, keypoints, R_w2c, t_w2c, cfg) -> tuple[np.ndarray, dict]:
    """(p times the evidence factor, info) for the contact term's p (T,4) of an init whose ankles (T,2,3) m are
    ``ankles_world`` (tensor or array); ``keypoints`` (kp2d, conf, K) tensors or arrays; ``cfg`` a
    :class:`~.energy_contact.ContactEnergyConfig` (``evidence``, ``evidence_sigma``, ``evidence_noise_px``,
    ``evidence_scale``)."""
    kp, conf, K, X, R, t = (None if v is None else _np(v) for v in (*keypoints, ankles_world, R_w2c, t_w2c))
    planted = np.stack((p[:, :2].max(1), p[:, 2:].max(1)), 1) >= 0.5 if cfg.evidence_scale == "self" else None
    z = keypoint_motion_z(kp, conf, X, R, t, K, cfg.evidence_sigma, min_noise_px=cfg.evidence_noise_px,
                          planted=planted)
    ev = evidence_factor(z, cfg.evidence)
    return p * ev, {"evidence_mean": float(ev.mean())}


def _np(v) -> np.ndarray:
    return v.detach().cpu().double().numpy() if hasattr(v, "detach") else np.asarray(v, np.float64)
