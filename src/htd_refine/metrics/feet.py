"""Feet and ground: the ground plane, penetration, floating, contact height, skating ratio, pops, amplitude.

NumPy only (float64). World frame y up, metres, seconds (:mod:`htd_refine.conventions`). Foot
points are ``(T, 4, 3)`` in the order left toe, left heel, right toe, right heel (the body's
``feet``). Definitions, equations and sources: ``docs/metrics.md`` ("Feet and ground").

* :func:`fit_ground` — a robust plane fit to the planted foot points (:class:`Ground`);
* :func:`ground_penetration` — frequency and mean depth of the lowest foot point below the ground
  (HuMoR's and RoHM's evaluation code);
* :func:`floating` / :func:`contact_height` — a planted foot above the ground by more than a stated
  height / how far a planted foot is from the ground;
* :func:`skating_ratio` — GMD's foot-skating ratio (also RoHM's evaluation);
* :func:`pops` — a foot point that moves fast where a reference's is still;
* :func:`amplitude_kept` — per-joint range of motion and peak speed as a share of a reference's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = [
    "UP",
    "Ground",
    "fit_ground",
    "parse_ground",
    "planted_feet",
    "foot_heights",
    "ground_penetration",
    "floating",
    "contact_height",
    "skating_ratio",
    "pops",
    "own_ground",
    "amplitude",
    "amplitude_kept",
    "feet_metrics",
    "FEET_METRIC_KEYS",
    "FEET_METRIC_UNITS",
]

UP = np.array([0.0, 1.0, 0.0])
#: a foot point slower than this (m/s) is planted (the post-processing's ξ_v)
PLANTED_SPEED = 0.1
#: sinking: the lowest foot point more than this (m) below the ground (issue 21)
PENETRATION_THRESHOLD = 0.02
#: floating: a planted foot's lowest point more than this (m) above the ground
FLOAT_THRESHOLD = 0.03
#: GMD's skating ratio: contact height (m), horizontal speed (m/s), averaging window (frames)
SKATE_HEIGHT, SKATE_SPEED, SKATE_WINDOW = 0.05, 0.5, 5
#: a pop: faster than POP_FAST where the reference is slower than POP_SLOW (m/s)
POP_FAST, POP_SLOW = 0.2, 0.1
#: "peak" speed: this percentile of a joint's speed over the clip (robust to one bad frame)
PEAK_PERCENTILE = 98.0
SIDES = ((0, 1), (2, 3))  # (toe, heel) of the left and the right foot


@dataclass(frozen=True)
class Ground:
    """The plane ``n·p = height`` (n unit, pointing up); ``method`` says how it was found."""

    height: float
    normal: tuple = (0.0, 1.0, 0.0)
    method: str = "given"
    points: int = 0  # planted points the fit used
    rms_m: float = float("nan")  # rms distance of the inliers to the plane

    def __post_init__(self):
        n = np.asarray(self.normal, np.float64).reshape(3)
        if not (np.isfinite(self.height) and np.all(np.isfinite(n)) and np.linalg.norm(n) > 0):
            raise ValueError(f"ground height {self.height!r} / normal {n.tolist()} must be finite (normal non-zero)")
        object.__setattr__(self, "normal", n / np.linalg.norm(n))
        object.__setattr__(self, "height", float(self.height))

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Signed height (m) of points ``(..., 3)`` above the plane."""
        return np.asarray(points, np.float64) @ self.normal - self.height

    def tilt_deg(self) -> float:
        return float(np.degrees(np.arccos(np.clip(self.normal @ UP, -1.0, 1.0))))

    def as_dict(self) -> dict:
        return {
            "height_m": self.height,
            "normal": self.normal.tolist(),
            "method": self.method,
            "points": int(self.points),
            "rms_m": None if not np.isfinite(self.rms_m) else float(self.rms_m),
            "tilt_deg": self.tilt_deg(),
        }


def parse_ground(spec) -> Optional[object]:
    """``--ground``: ``"auto"`` (fit), ``"none"`` (no ground: None) or ``"y=H"`` (a level ground at H m)."""
    s = str(spec).strip().lower()
    if s in ("auto", "none"):
        return s if s == "auto" else None
    if s.startswith("y="):
        try:
            h = float(s[2:])
        except ValueError:
            h = float("nan")
        if not np.isfinite(h):
            raise ValueError(f"--ground {spec!r}: the height must be a finite number of metres, e.g. y=0 or y=-0.95")
        return Ground(h, UP, "given")
    raise ValueError(f"--ground {spec!r}: expected auto, none or y=HEIGHT (metres, e.g. y=0)")


def _check_feet(feet, name: str = "feet") -> np.ndarray:
    f = np.asarray(feet, np.float64)
    if f.ndim != 3 or f.shape[1:] != (4, 3):
        raise ValueError(f"{name} must be shaped (T, 4, 3), got {f.shape}")
    return f


def _speeds(feet: np.ndarray, fps: float) -> np.ndarray:
    """(T, 4) speed of each point, m/s: the larger of the steps into and out of the frame."""
    T = feet.shape[0]
    if T < 2:
        return np.zeros(feet.shape[:2])
    step = np.linalg.norm(np.diff(feet, axis=0), axis=-1) * fps  # (T-1, 4)
    into = np.concatenate((step[:1], step), 0)
    out = np.concatenate((step, step[-1:]), 0)
    return np.maximum(into, out)


def planted_feet(feet: np.ndarray, fps: float = 30.0, speed: float = PLANTED_SPEED, up=UP) -> np.ndarray:
    """(T, 2) bool, left / right foot planted: the foot's lower point (toe or heel) moves slower than ``speed``."""
    f = _check_feet(feet)
    v = _speeds(f, fps)
    h = f @ (np.asarray(up, np.float64) / np.linalg.norm(up))
    out = np.zeros((f.shape[0], 2), bool)
    for s, (a, b) in enumerate(SIDES):
        low = np.where(h[:, a] <= h[:, b], a, b)
        out[:, s] = v[np.arange(f.shape[0]), low] < speed
    return out


def fit_ground(
    feet: np.ndarray,
    fps: float = 30.0,
    planted: Optional[np.ndarray] = None,
    speed: float = PLANTED_SPEED,
    min_points: int = 10,
    max_tilt_deg: float = 10.0,
    level: bool = False,
) -> Ground:
    """A robust plane fit to the planted foot points.

    Per frame and foot, the lower of toe and heel is a candidate when the foot is planted (``planted``
    (T, 2), default :func:`planted_feet`). The plane ``y = a x + b z + c`` is fitted by iteratively
    reweighted least squares (Tukey's biweight, scale from the MAD, at least 5 mm), with a ridge on the
    slopes so that points bunched in one place (a person standing) give a level plane; a tilt beyond
    ``max_tilt_deg`` (or ``level=True``) falls back to a level plane at the robust height. Fewer than
    ``min_points`` candidates (a jump, a swimmer, a clip in the air): the **fallback** is a level plane
    at the 1st percentile of all foot-point heights, ``method="lowest foot points (no contact)"``.
    """
    f = _check_feet(feet)
    if not np.all(np.isfinite(f)):
        raise ValueError("foot points contain NaN or Inf: no ground can be fitted")
    T = f.shape[0]
    pl = planted_feet(f, fps, speed) if planted is None else np.asarray(planted, bool).reshape(T, 2)
    pts = []
    for s, (a, b) in enumerate(SIDES):
        low = np.where(f[:, a, 1] <= f[:, b, 1], a, b)
        pts.append(f[np.arange(T), low][pl[:, s]])
    P = np.concatenate(pts, 0) if pts else np.zeros((0, 3))
    if P.shape[0] < min_points:
        return Ground(float(np.percentile(f[..., 1], 1.0)), UP, "lowest foot points (no contact)", int(P.shape[0]))
    x, y, z = P[:, 0] - P[:, 0].mean(), P[:, 1], P[:, 2] - P[:, 2].mean()
    A = np.stack((x, z, np.ones_like(x)), 1)
    w = np.ones(len(y))
    ridge = np.diag([1.0, 1.0, 0.0]) * 0.01 * len(y)  # (0.1 m)^2 of horizontal spread per point before a slope counts
    coef = np.array([0.0, 0.0, np.median(y)])
    for _ in range(20):
        r = y - A @ coef
        sigma = max(1.4826 * np.median(np.abs(r - np.median(r))), 0.005)
        u = r / (4.685 * sigma)
        w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
        Aw = A * w[:, None]
        new = np.linalg.solve(Aw.T @ A + (0.0 if level else 1.0) * ridge + 1e-12 * np.eye(3), Aw.T @ y)
        if level:
            new[:2] = 0.0
            new[2] = (w @ y) / max(w.sum(), 1e-12)
        if np.max(np.abs(new - coef)) < 1e-7:
            coef = new
            break
        coef = new
    a, b, c = coef
    n = np.array([-a, 1.0, -b])
    s = np.linalg.norm(n)
    # c is the height at the centroid (x, z centred): back to world coordinates
    height = (c - a * P[:, 0].mean() - b * P[:, 2].mean()) / s
    g = Ground(
        height, n / s, "plane fit to planted feet" if not level else "level fit to planted feet", int(P.shape[0])
    )
    if not level and g.tilt_deg() > max_tilt_deg:
        return fit_ground(f, fps, pl, speed, min_points, max_tilt_deg, level=True)
    r = g.heights(P)
    inl = w > 0
    return Ground(
        g.height,
        g.normal,
        g.method,
        int(P.shape[0]),
        float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else float("nan"),
    )


def _ground(ground) -> Ground:
    if isinstance(ground, Ground):
        return ground
    return Ground(float(ground), UP, "given")


def foot_heights(feet: np.ndarray, ground) -> np.ndarray:
    """(T, 4) signed heights (m) of the foot points above ``ground`` (a :class:`Ground` or a level height)."""
    return _ground(ground).heights(_check_feet(feet))


def ground_penetration(feet: np.ndarray, ground, threshold: float = PENETRATION_THRESHOLD, per_frame: bool = False):
    """Penetration of the lowest foot point: ``d_t = max(0, −min_k h_k^t)`` (m).

    Returns ``(freq %, depth mm)``: the share of frames with ``d_t > threshold`` and the mean of
    ``d_t`` over **all** frames (RoHM's reduction; 0 where above the ground). ``per_frame``: ``d_t``
    (T,) in metres.
    """
    d = np.maximum(0.0, -foot_heights(feet, ground).min(axis=1))
    if per_frame:
        return d
    if d.size == 0:
        return float("nan"), float("nan")
    return float((d > threshold).mean() * 100.0), float(d.mean() * 1000.0)


def _planted_heights(feet, ground, planted) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) height of each foot's lower point and the (T, 2) planted mask."""
    h = foot_heights(feet, ground)
    low = np.stack([np.minimum(h[:, a], h[:, b]) for a, b in SIDES], 1)
    return low, np.asarray(planted, bool).reshape(low.shape)


def floating(
    feet: np.ndarray, ground, planted: np.ndarray, threshold: float = FLOAT_THRESHOLD, per_frame: bool = False
):
    """Share (%) of planted foot-frames whose lowest point is more than ``threshold`` above the ground.

    ``planted`` (T, 2): left / right foot planted (the reference's, :func:`planted_feet`). ``per_frame``:
    (T, 2) float 1/0 on planted foot-frames, NaN elsewhere.
    """
    low, pl = _planted_heights(feet, ground, planted)
    v = np.where(pl, (low > threshold).astype(float), np.nan)
    if per_frame:
        return v
    return float(np.nanmean(v) * 100.0) if pl.any() else float("nan")


def contact_height(feet: np.ndarray, ground, planted: np.ndarray, per_frame: bool = False):
    """Mean distance (mm) of a planted foot's lowest point from the ground, ``|min(h_toe, h_heel)|``.

    ``per_frame``: (T, 2) in metres, NaN where the foot is not planted.
    """
    low, pl = _planted_heights(feet, ground, planted)
    v = np.where(pl, np.abs(low), np.nan)
    if per_frame:
        return v
    return float(np.nanmean(v) * 1000.0) if pl.any() else float("nan")


def skating_ratio(
    feet: np.ndarray,
    ground,
    fps: float = 30.0,
    height: float = SKATE_HEIGHT,
    speed: float = SKATE_SPEED,
    window: int = SKATE_WINDOW,
    per_frame: bool = False,
):
    """GMD's foot-skating ratio (%): frames where a foot point near the ground slides.

    A point skates on step t → t+1 when it is below ``height`` above the ground on both frames and
    its horizontal speed (the component across the ground normal) is above ``speed`` both on that
    step and averaged over ``window`` steps (a centred moving average, zero-padded as GMD's
    ``uniform_filter1d(mode='constant')``); a frame skates when any foot point does. Ratio over the
    T − 1 steps. ``per_frame``: (T−1,) 1/0.
    """
    g = _ground(ground)
    f = _check_feet(feet)
    if f.shape[0] < 2:
        return np.zeros(0) if per_frame else float("nan")
    d = np.diff(f, axis=0)
    d_h = d - (d @ g.normal)[..., None] * g.normal
    v = np.linalg.norm(d_h, axis=-1) * fps  # (T-1, 4)
    k = np.ones(window) / window
    pad = window // 2
    v_avg = np.stack([np.convolve(np.pad(v[:, i], (pad, window - 1 - pad)), k, mode="valid") for i in range(4)], 1)
    h = g.heights(f)
    low = (h[:-1] < height) & (h[1:] < height)
    sk = (low & (v > speed) & (v_avg > speed)).any(axis=1).astype(float)
    return sk if per_frame else float(sk.mean() * 100.0)


def pops(
    feet: np.ndarray,
    ref_feet: np.ndarray,
    fps: float = 30.0,
    fast: float = POP_FAST,
    slow: float = POP_SLOW,
    per_frame: bool = False,
):
    """Pops per 1,000 frames: (step, foot point) pairs moving faster than ``fast`` where the reference's
    same point moves slower than ``slow`` (m/s; speed of the step t−1 → t).

    ``per_frame``: (T−1,) count of popping points per step (0–4); ``pop frames`` = steps with any.
    """
    f, r = _check_feet(feet), _check_feet(ref_feet, "ref_feet")
    if f.shape != r.shape:
        raise ValueError(f"feet {f.shape} and ref_feet {r.shape} must have the same shape")
    if f.shape[0] < 2:
        return np.zeros(0) if per_frame else float("nan")
    vf = np.linalg.norm(np.diff(f, axis=0), axis=-1) * fps
    vr = np.linalg.norm(np.diff(r, axis=0), axis=-1) * fps
    n = ((vf > fast) & (vr < slow)).sum(axis=1).astype(float)
    return n if per_frame else float(n.mean() * 1000.0)


def amplitude(joints: np.ndarray, fps: float = 30.0, root: int = 0, percentile: float = PEAK_PERCENTILE) -> dict:
    """Per joint (J,): ``rom`` (m) = ‖P_{98} − P_2‖ of the root-relative position over the clip (per
    world axis), ``peak_speed`` (m/s) = the ``percentile``-th percentile of its world speed."""
    j = np.asarray(joints, np.float64)
    if j.ndim != 3 or j.shape[-1] != 3 or j.shape[0] < 3:
        raise ValueError(f"joints must be shaped (T>=3, J, 3), got {j.shape}")
    rel = j - j[:, root : root + 1]
    rom = np.linalg.norm(np.percentile(rel, 98.0, axis=0) - np.percentile(rel, 2.0, axis=0), axis=-1)
    v = np.linalg.norm(np.diff(j, axis=0), axis=-1) * fps
    return {"rom": rom, "peak_speed": np.percentile(v, percentile, axis=0)}


def amplitude_kept(pred: np.ndarray, ref: np.ndarray, fps: float = 30.0, joints=None) -> dict:
    """``{"rom": %, "peak_speed": %}`` per joint (or for ``joints`` indices): pred / ref × 100."""
    a, b = amplitude(pred, fps), amplitude(ref, fps)
    idx = slice(None) if joints is None else list(joints)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {k: np.where(b[k][idx] > 1e-9, a[k][idx] / b[k][idx] * 100.0, np.nan) for k in a}


#: Keys of :func:`feet_metrics` (units in :data:`FEET_METRIC_UNITS`).
FEET_METRIC_KEYS = ("pen_freq", "pen_depth", "float_freq", "contact_height", "skate_ratio", "pops")
FEET_METRIC_UNITS = {
    "pen_freq": "%",
    "pen_depth": "mm",
    "float_freq": "%",
    "contact_height": "mm",
    "skate_ratio": "%",
    "pops": "/1000 frames",
}


def own_ground(feet: np.ndarray, ref_feet: np.ndarray, fps: float = 30.0) -> Ground:
    """The motion's own ground: :func:`fit_ground` on ``feet`` at the frames where the reference's feet are
    planted (the reference gives the timing, the motion the positions)."""
    return fit_ground(feet, fps, planted=planted_feet(ref_feet, fps))


def feet_metrics(
    feet: np.ndarray, ref_feet: np.ndarray, ground=None, fps: float = 30.0, per_frame: bool = False
) -> dict:
    """Every feet metric of ``feet`` against a reference (the GT, or the input where there is none).

    The reference gives the planted feet (floating, contact height) and the still points (pops).
    ``ground`` None (default): the motion's **own** ground (:func:`own_ground`), so that a world offset
    between the motion and the reference (an HMR's world is not the GT's) does not count as penetration or
    floating, while feet that do not stay on one plane do; or a :class:`Ground` / level height. ``per_frame``:
    arrays whose concatenate-then-mean over clips (:func:`htd_refine.metrics.aggregate`) gives the
    pooled value in the units of :data:`FEET_METRIC_UNITS`.
    """
    f, r = _check_feet(feet), _check_feet(ref_feet, "ref_feet")
    g = own_ground(f, r, fps) if ground is None else _ground(ground)
    pl = planted_feet(r, fps)
    d = ground_penetration(f, g, per_frame=True)
    pf = {
        "pen_freq": (d > PENETRATION_THRESHOLD).astype(float) * 100.0,
        "pen_depth": d * 1000.0,
        "float_freq": floating(f, g, pl, per_frame=True).ravel() * 100.0,
        "contact_height": contact_height(f, g, pl, per_frame=True).ravel() * 1000.0,
        "skate_ratio": skating_ratio(f, g, fps, per_frame=True) * 100.0,
        "pops": pops(f, r, fps, per_frame=True) * 1000.0,
    }
    if per_frame:
        return pf
    return {k: (float(np.nanmean(v)) if v.size and not np.all(np.isnan(v)) else float("nan")) for k, v in pf.items()}
