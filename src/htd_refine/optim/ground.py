"""Feet on the ground (issue 21): the ground plane, a lock that lets go smoothly, planted feet at ground height.

Used by :func:`htd_refine.optim.postproc.postprocess` on the contact targets before the IK; all NumPy.
Contact points are :data:`~htd_refine.optim.postproc.CONTACT_NAMES` (COCO ankles, wrists, then the four
foot points: left toe, left heel, right toe, right heel).

* **Ground** (:func:`resolve_ground`): ``"auto"`` fits a plane robustly to the planted foot points
  (:func:`htd_refine.metrics.feet.fit_ground`; planted = the lock weight of the foot ≥ 0.5); a number is
  a level ground at that height; None switches the ground off. A motion without contact (a jump, a
  swimmer: fewer than 10 planted foot-frames, or than 1 % of them in a long motion) gets the fit's
  fallback (a level plane at the lowest foot points), which is **reported but not used**: nothing is
  snapped or clamped.
* **Blended lock** (:func:`blended_lock`): the paper's forward lock written on the correction
  ``δ = Ĵ − J``: ``δ^t = p^t (δ^{t−1} − ΔJ^t) + (1 − p^t) D(δ^{t−1})``. The paper's lock has ``D = 0``:
  a foot held at its anchor while the refined motion drifts away from it jumps back in one frame when
  ``p`` drops (a pop). Here ``D`` shrinks ``|δ|`` by at most ``release_speed / fps`` per frame, so the
  release adds at most ``release_speed`` (default 0.07 m/s) to the foot's speed, over as many frames as
  the correction needs; a foot that plants again during the release is re-anchored where it is. ``hold_max``
  (the depth lock's ``PostprocConfig.depth_hold_max`` = 10 cm) caps ``|δ|``: a foot the refined motion carries
  further is not standing still, and follows the motion at that offset instead of being pinned.
* **Planted feet at ground height** (:func:`ground_targets`): per foot, the lowest of its toe/heel
  targets is brought to the ground (both points and the ankle move by the same vertical shift, the
  foot's shape is kept), weighted by the lock weight, beyond a dead zone of ``snap_tol`` (1 cm: a clean
  motion's rolling contact stays as it is) and only within ``band`` (5 cm: a foot far from the plane is
  on something else); the shift is low-passed over time (Gaussian ``blend_sigma`` frames) so it eases in
  and out. **No foot point below the ground**: every foot-point target is raised to at least
  ``−max(2 mm, 2 × the fit's rms)`` (the ankle follows its foot).
* **Contacts from the ground** (:func:`ground_contact`, ``PostprocConfig.ground_contact_speed`` = 0.3 m/s): a
  foot within 2 cm of the ground also locks, ``clamp(g (1 − v/0.3))`` of its own refined speed, by default
  on the lock along the camera ray only (``ground_contact_depth_only``), where holding costs no reprojection.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..metrics.feet import UP, Ground, fit_ground

#: least share of the foot-frames (T x 2) that must be planted for ``ground="auto"`` to fit a plane
MIN_PLANTED_SHARE = 0.01
#: the ramped release (:func:`ramped_lock`) limits a target's acceleration only below this speed (m/s)
RAMP_TO = 0.3
FOOT = (4, 5, 6, 7)  # indices of the foot points among the 8 contact points
SIDES = ((4, 5, 0), (6, 7, 1))  # (toe, heel, COCO ankle) of the left and right foot


def blended_lock(points: np.ndarray, p: np.ndarray, fps: float, release_speed: Optional[float],
                 hold_max: Optional[float] = None, accel: Optional[float] = None) -> np.ndarray:
    """Lock targets (T,N,3) with a rate-limited release (module docstring); ``release_speed`` None = the paper's.

    ``hold_max`` (m, with a release speed): the correction ``|δ|`` never exceeds it: a "planted" point the refined
    motion carries further away than that is not held still but follows the motion at that offset (no pop).
    ``accel`` (m/s², with a release speed; None = off): a held or releasing point's target speeds up by at most
    ``accel / fps`` m/s per frame (:func:`ramped_lock`), so a foot let go accelerates instead of jumping to the
    motion's speed.
    """
    T = points.shape[0]
    out = np.empty_like(points)
    out[0] = points[0]
    if release_speed is None:
        for t in range(1, T):
            out[t] = p[t, :, None] * out[t - 1] + (1.0 - p[t, :, None]) * points[t]
        return out
    if accel is not None:
        return ramped_lock(points, p, fps, release_speed, hold_max, accel)
    r = float(release_speed) / float(fps)
    d = np.zeros(points.shape[1:])
    for t in range(1, T):
        hold = d - (points[t] - points[t - 1])
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        rel = d * np.clip(1.0 - r / np.maximum(n, 1e-12), 0.0, 1.0)
        d = p[t, :, None] * hold + (1.0 - p[t, :, None]) * rel
        if hold_max is not None:
            d *= np.minimum(1.0, hold_max / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12))
        out[t] = points[t] + d
    return out


def ramped_lock(points: np.ndarray, p: np.ndarray, fps: float, release_speed: float, hold_max: Optional[float],
                accel: float) -> np.ndarray:
    """:func:`blended_lock`'s targets (T,N,3) with the target's speed ramped: where the point is held (p > 0) or
    still carries a correction, its per-frame displacement grows by at most ``accel / fps²`` m a frame (its speed
    by ``accel / fps`` m/s) until it reaches :data:`RAMP_TO` (0.3 m/s, above a pop's 0.2); from there on, and when
    slowing down, it is not limited (a swing is followed at any acceleration, so the lag stays one ramp's). The
    lag this leaves is the correction, released as before at ``release_speed``."""
    r, a = float(release_speed) / float(fps), float(accel) / float(fps) ** 2
    free = RAMP_TO / float(fps)
    out = np.empty_like(points)
    out[0] = points[0]
    d, u = np.zeros(points.shape[1:]), np.zeros(points.shape[1:])
    for t in range(1, points.shape[0]):
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        active = (p[t, :, None] > 0) | (n > 1e-9)
        rel = d * np.clip(1.0 - r / np.maximum(n, 1e-12), 0.0, 1.0)
        dn = p[t, :, None] * (d - (points[t] - points[t - 1])) + (1.0 - p[t, :, None]) * rel
        v = points[t] + dn - out[t - 1]
        su = np.linalg.norm(u, axis=-1, keepdims=True)
        sv, cap = np.linalg.norm(v, axis=-1, keepdims=True), su + a
        u = v * np.where(active & (su < free) & (sv > cap), cap / np.maximum(sv, 1e-12), 1.0)
        d = out[t - 1] + u - points[t]
        if hold_max is not None:
            d *= np.minimum(1.0, hold_max / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12))
        out[t] = points[t] + d
        u = out[t] - out[t - 1]
    return out


def resolve_ground(spec, feet: np.ndarray, p_feet: np.ndarray, fps: float,
                   max_tilt_deg: float = 10.0) -> tuple[Optional[Ground], dict]:
    """(ground or None, info). ``spec``: "auto", None / "none", a number (level height, m) or a :class:`Ground`;
    "auto": a fitted plane tilted at most ``max_tilt_deg`` (else level)."""
    if spec is None or (isinstance(spec, str) and spec.lower() == "none"):
        return None, {"method": "none", "used": False}
    if isinstance(spec, Ground):
        g = spec
    elif isinstance(spec, str) and spec.lower() == "auto":
        planted = np.stack((p_feet[:, 0] >= 0.5, p_feet[:, 2] >= 0.5), 1)  # foot points take their ankle's speed
        # A plane from a handful of planted foot-frames is applied (snapped, clamped) to every frame: in a long
        # motion it must rest on at least 1 % of the foot-frames, not on ten slow moments of a swing (a 10,000-
        # frame walk with 21 such frames got a ground 4 cm above its true floor and a third of its frames raised).
        least = max(10, int(np.ceil(MIN_PLANTED_SHARE * planted.size)))
        g = fit_ground(feet, fps, planted=planted, min_points=least, max_tilt_deg=max_tilt_deg)
    else:
        try:
            h = float(spec)
        except (TypeError, ValueError):
            raise ValueError(f"ground must be 'auto', 'none' or a height in metres, got {spec!r}") from None
        g = Ground(h, UP, "given")  # raises on NaN / Inf
    used = not g.method.startswith("lowest foot points")
    return g, {**g.as_dict(), "used": used}


def _gauss(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian low-pass over axis 0 (edges held)."""
    if sigma <= 0 or x.shape[0] < 2:
        return x
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = np.concatenate((np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)), 0)
    out = np.zeros_like(x)
    for i, w in enumerate(k):
        out += w * pad[i:i + x.shape[0]]
    return out


def ground_targets(targets: np.ndarray, p: np.ndarray, ground: Ground, band: float = 0.05, snap_tol: float = 0.01,
                   blend_sigma: float = 3.0, clamp: bool = True) -> tuple[np.ndarray, dict]:
    """Targets (T,8,3) with planted feet on the ground and no foot point below it; (targets, stats)."""
    n = ground.normal
    tg = targets.copy()
    h = ground.heights(tg)  # (T, 8)
    T = tg.shape[0]
    shift = np.zeros((T, 2))
    for s, (a, b, _) in enumerate(SIDES):
        low = np.minimum(h[:, a], h[:, b])
        w = np.maximum(p[:, a], p[:, b]) * np.clip((band - np.abs(low)) / (0.5 * band), 0.0, 1.0)
        shift[:, s] = -w * (low - np.clip(low, -snap_tol, snap_tol))  # only beyond the dead zone
    shift = _gauss(shift, blend_sigma)
    for s, (a, b, c) in enumerate(SIDES):
        for k in (a, b, c):
            tg[:, k] += shift[:, s, None] * n
    floor = -max(0.002, 2.0 * (ground.rms_m if np.isfinite(ground.rms_m) else 0.0))
    raised = np.zeros((T, 2))
    if clamp:
        h = ground.heights(tg)
        for s, (a, b, c) in enumerate(SIDES):
            up = np.maximum(0.0, floor - np.minimum(h[:, a], h[:, b]))
            raised[:, s] = up
            for k in (a, b, c):
                tg[:, k] += up[:, None] * n
    stats = {"snap_mean_mm": float(np.abs(shift).mean() * 1000), "snap_max_mm": float(np.abs(shift).max() * 1000),
             "raised_frames": int((raised > 0).any(1).sum()), "raised_max_mm": float(raised.max() * 1000),
             "clamp_floor_mm": floor * 1000}
    return tg, stats


def ground_contact(points: np.ndarray, fps: float, ground: Ground, speed: float, height: float = 0.02,
                   gain: float = 1.0) -> np.ndarray:
    """(T,8) lock weights from the ground (an option, ``PostprocConfig.ground_contact_speed``): per foot, the
    lower toe/heel within ``height`` of the ground (fading to 0 at 2 × height) and its own speed v give
    ``clamp(gain·(1 − v/speed), 0, 1)`` for the toe, heel and ankle; 0 for the wrists."""
    T = points.shape[0]
    out = np.zeros((T, 8))
    if T < 2:
        return out
    step = np.linalg.norm(np.diff(points, axis=0), axis=-1) * fps
    v = np.concatenate((step[:1], step), 0)  # speed into the frame, as contact_speeds
    h = ground.heights(points)
    for a, b, c in SIDES:
        low = np.minimum(h[:, a], h[:, b])
        near = np.clip((2 * height - low) / height, 0.0, 1.0)
        vv = np.minimum(v[:, a], v[:, b])
        w = near * np.clip(gain * (1.0 - vv / speed), 0.0, 1.0)
        out[:, a] = out[:, b] = out[:, c] = w
    return out


def clamp_tilt(ground: Ground, feet: np.ndarray, planted: np.ndarray, max_deg: float) -> Ground:
    """``ground`` with its tilt cut to ``max_deg`` (the normal turned towards up in its own vertical plane) and its
    height the median of the planted lower foot points' heights along the new normal (feet (T,4,3) m, planted
    (T,2) bool); unchanged when it tilts less (round 7, ``ContactEnergyConfig.refit_tilt_clamp_deg``)."""
    tilt = np.radians(ground.tilt_deg())
    lim = np.radians(float(max_deg))
    if tilt <= lim or tilt < 1e-9:
        return ground
    n = np.asarray(ground.normal, np.float64)
    side = n - (n @ UP) * UP
    side /= np.linalg.norm(side)
    m = np.cos(lim) * UP + np.sin(lim) * side
    low = []
    for s, (a, b) in enumerate(((0, 1), (2, 3))):
        k = np.where(feet[:, a, 1] <= feet[:, b, 1], a, b)
        low.append(feet[np.arange(feet.shape[0]), k][planted[:, s]])
    P = np.concatenate(low, 0)
    h = P @ m
    med = float(np.median(h))
    r = h - med
    inl = np.abs(r) < 4.685 * max(1.4826 * float(np.median(np.abs(r))), 0.005)
    return Ground(med, tuple(m), ground.method + f" (tilt cut to {max_deg:g} deg)", int(P.shape[0]),
                  float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else float("nan"))
