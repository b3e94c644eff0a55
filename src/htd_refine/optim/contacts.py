"""The contact points of the post-processing (:mod:`.postproc`): their names, speeds and stationary
probability, and the lock targets (forward lock, hysteresis runs, split along the camera ray)."""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch

from ..conventions import camera_to_world, world_to_camera

XI_V = 0.1  # m/s
#: COCO-17 indices of the contact joints and the cue joint whose speed each contact point uses.
COCO_CONTACTS = {"left_ankle": 15, "right_ankle": 16, "left_wrist": 9, "right_wrist": 10}
FOOT_POINT_SPEED_FROM = (15, 15, 16, 16)  # left toe, left heel, right toe, right heel
CONTACT_NAMES = (
    "left_ankle",
    "right_ankle",
    "left_wrist",
    "right_wrist",
    "left_toe",
    "left_heel",
    "right_toe",
    "right_heel",
)


def stationary_probability(speed: torch.Tensor, xi_v: float = XI_V) -> torch.Tensor:
    """``p_s = max(0, 1 − speed / ξ_v)``; speed in m/s, any shape."""
    return (1.0 - speed / xi_v).clamp(min=0.0)


def contact_targets(points: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Contact-lock targets ``Ĵ^t = p^t Ĵ^{t−1} + (1 − p^t) J^t``, ``Ĵ^0 = J^0``.

    points (T,N,3) m, p (T,N) in [0,1]. Runs forward in time (see the module docstring).
    """
    T = points.shape[0]
    out = np.empty_like(points)
    out[0] = points[0]
    for t in range(1, T):
        out[t] = p[t, :, None] * out[t - 1] + (1.0 - p[t, :, None]) * points[t]
    return out


def contact_runs(speed: np.ndarray, xi_v: float = XI_V, enter: float = 0.5, min_frames: int = 4) -> np.ndarray:
    """(T,N) bool: frames inside a contact run, per point, from speeds (T,N) m/s.

    Hysteresis: a run starts at a frame slower than ``enter·ξ_v`` and goes on while the speed stays
    ≤ ξ_v (so one noisy frame between the two thresholds neither starts nor ends a contact);
    runs shorter than ``min_frames`` are dropped.
    """
    T, N = speed.shape
    out = np.zeros((T, N), bool)
    for n in range(N):
        t = 0
        while t < T:
            if speed[t, n] < enter * xi_v:
                e = t
                while e < T and speed[e, n] <= xi_v:
                    e += 1
                if e - t >= min_frames:
                    out[t:e, n] = True
                t = e
            else:
                t += 1
    return out


def run_targets(
    points: np.ndarray, runs: np.ndarray, blend: int = 3, strength: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """(targets (T,N,3), weight (T,N) in [0,1]) of the run lock.

    Inside each run of ``runs`` (T,N) the target is ``P + w (M − P)`` with M the run's median
    position and ``w`` rising linearly from ``1/(blend+1)`` at the run's ends to 1 ``blend`` frames
    in (so the foot is carried onto its planted position instead of jumping), times ``strength``;
    outside runs the target is the point itself and the weight 0.
    """
    T, N = runs.shape
    targets = points.copy()
    weight = np.zeros((T, N))
    for n in range(N):
        r = runs[:, n].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], r, [0]))))
        for a, b in zip(edges[::2], edges[1::2]):
            M = np.median(points[a:b, n], axis=0)
            k = np.arange(a, b)
            w = np.minimum(1.0, np.minimum(k - a + 1, b - k) / (blend + 1.0)) if blend > 0 else np.ones(b - a)
            targets[a:b, n] = points[a:b, n] + (strength * w[:, None]) * (M - points[a:b, n])
            weight[a:b, n] = w
    return targets, weight


def split_targets(points: np.ndarray, lateral: np.ndarray, depth: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Targets (T,N,3) whose component along each point's camera ray comes from ``depth`` and whose
    components across it from ``lateral`` (both (T,N,3) targets of ``points``; ``centers`` (T,3)
    the camera centres in the world)."""
    ray = points - centers[:, None]
    ray /= np.maximum(np.linalg.norm(ray, axis=-1, keepdims=True), 1e-9)
    dl, dd = lateral - points, depth - points
    along = (dd * ray).sum(-1, keepdims=True) * ray
    across = dl - (dl * ray).sum(-1, keepdims=True) * ray
    return points + along + across


def contact_points(out) -> torch.Tensor:
    """(T,8,3) contact points of a BodyOutput, in :data:`CONTACT_NAMES` order."""
    idx = list(COCO_CONTACTS.values())
    return torch.cat((out.coco17[:, idx], out.feet), dim=1)


def contact_speeds(
    coco_world: torch.Tensor,
    contacts_world: torch.Tensor,
    fps: float,
    vel_hat: Optional[torch.Tensor] = None,
    R_w2c: Optional[torch.Tensor] = None,
    t_w2c: Optional[torch.Tensor] = None,
    speed_frame: str = "world",
    sigma: float = 0.0,
) -> torch.Tensor:
    """Speeds (T,8) m/s of the contact points; frame 0 copies frame 1 (no velocity there).

    ``sigma`` > 0 (frames): the feet's (ankles, toes, heels) velocity *vectors* are low-passed over time
    (Gaussian) before their norm (:func:`smooth_feet`): the cue's per-frame noise averages out while a
    moving foot's velocity, which keeps its direction, does not.
    """
    T = coco_world.shape[0]
    scale = fps  # the vectors are per frame but the camera cue's (already m/s); the norm is scaled after
    if vel_hat is None:
        v = contacts_world[1:] - contacts_world[:-1]
    else:
        idx = list(COCO_CONTACTS.values()) + list(FOOT_POINT_SPEED_FROM)
        if speed_frame == "camera":
            v, scale = vel_hat[1:, idx], 1.0
        elif speed_frame == "world":
            cam = world_to_camera(coco_world, R_w2c, t_w2c)  # each frame in its own camera
            pred_cam = cam[:-1] + vel_hat[1:] / fps  # frame t's joints in camera t, t = 1..T-1
            pred_world = camera_to_world(pred_cam, R_w2c[1:], t_w2c[1:])
            v = (pred_world - coco_world[:-1])[:, idx]
        else:
            raise ValueError(f"speed_frame must be 'world' or 'camera', got {speed_frame!r}")
    if T < 2:
        return v.new_zeros(T, 8)
    s = smooth_feet(v, sigma).norm(dim=-1) * scale
    return torch.cat((s[:1], s), dim=0)


#: indices of the feet among the contact points (ankles, toes, heels): what ``sigma`` smooths
FEET_IDX = (0, 1, 4, 5, 6, 7)


def smooth_feet(v: torch.Tensor, sigma: float) -> torch.Tensor:
    """(T',8,3) velocity vectors with the feet's low-passed over axis 0 (Gaussian, ``sigma`` frames, edges
    renormalised); ``sigma`` ≤ 0 returns ``v`` itself."""
    if sigma <= 0 or v.shape[0] < 2:
        return v
    r = int(np.ceil(3 * sigma))
    k = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=v.dtype, device=v.device) / sigma) ** 2)
    idx = list(FEET_IDX)
    x = v[:, idx]  # (T', 6, 3)
    Tn = x.shape[0]
    num = torch.zeros_like(x)
    den = x.new_zeros(Tn, 1, 1)
    for i, w in enumerate(k):
        o = i - r
        lo, hi = max(0, -o), min(Tn, Tn - o)
        if lo < hi:
            num[lo:hi] += w * x[lo + o:hi + o]
            den[lo:hi] += w
    out = v.clone()
    out[:, idx] = num / den
    return out


def sliding(points: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Contact-weighted mean displacement per frame (N,) m: ``Σ_t w^t ‖P^t − P^{t−1}‖ / Σ_t w^t``, ``w^t = min(p^t,
    p^{t−1})``."""
    d = np.linalg.norm(points[1:] - points[:-1], axis=-1)
    w = np.minimum(p[1:], p[:-1])
    return (d * w).sum(0) / np.maximum(w.sum(0), 1e-9)
