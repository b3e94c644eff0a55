"""Floor evidence for the body-shape estimate: the ray of a planted foot meets the floor at a metric depth.

:func:`htd_refine.optim.shape.estimate_shape` measures bone lengths in the image against the mean body placed
at the init's depth. An HMR's depth is off by a few per cent (the dev pool's worst clip of seed 2: 5.4 % too
far), and every 2D bone factor is off by the same ratio: from the image alone a far init and a tall subject
look the same. Where the camera is metric and placed in a world whose floor is y = 0, the ray through a
planted ankle keypoint meets the plane (or the floor ``ground_y`` a user knows) at the ankle's height above the
floor at a metric point; its depth
against the init's ankle depth is the init's depth error (:func:`ray_depth_factor`), independent of it.

**Opt-in** (``estimate_shape(floor=True)``, ``benchmarks/shape_estimate.py --floor on``), and only for a camera
that is not recovered from the roots: such a camera (GVHMR's) moves with the init's own depth error and
world-root drift (the true body posed in the dev pool's GVHMR-like inits' worlds has its planted foot −0.03 to
+0.17 m off y = 0), so it is no independent measure; the estimate then stays the 2D one. The depth from the ray
is as good as the camera's pitch: at a ray 19° below the horizon 1° of pitch error is 5.6 % of depth, so a
SLAM camera with a degree of drift misleads it (docs/results.md, "Body shape"). A foot is planted where its ankle
keypoint stays on the floor point its ray met in the frame before, projected by the camera of this one (round 8,
``still="world"``): under a moving camera a planted foot moves in the image, and the image's own stillness found
planted feet only on the camera's slow frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from ..conventions import camera_centres, world_to_camera

ANKLES = (15, 16)  # COCO-17 left, right ankle


@dataclass
class RayDepth:
    """Outcome of :func:`ray_depth_factor`: the init's depth / the floor's (median over planted frames)."""

    factor: float = 1.0
    frames: int = 0
    spread: float = float("nan")  # interquartile range of the per-frame factors
    reason: str = ""
    log_mad: float = float("nan")  # 1.4826 x the median absolute deviation of the log factors (their own noise)
    transport: float = 1.0  # the 2D size factor over all frames / at the rays' frames (``frame_size``; 1: none)


@dataclass(frozen=True)
class FloorRule:
    """How much of the rays' depth factor the shape estimate applies (round 6): the floor's measure and the init's
    depth combined by their precisions, instead of a hard count of planted frames and a fixed dead band.

    The floor's log factor has a standard error ``sigma = sqrt(sys_sigma^2 + (pi/2) log_mad^2 / (rays /
    corr_frames))`` (a median's, of rays in runs of ``corr_frames`` correlated frames, plus the rays' systematic
    error with the true floor); the init's depth is off by ``init_sigma`` (log) a priori. The applied log factor is
    the floor's, soft-thresholded by ``z`` of its own standard errors (a factor within the rays' own noise is no
    evidence), times ``p / (p + sigma^2)`` with ``p = init_sigma^2 + heavy * (that log factor)^2``: few or scattered
    rays move the estimate little, many consistent ones most of the way, and a large consistent factor nearly all of
    it (the prior on the init's depth error is heavy-tailed: an HMR's is ~2 % but 5-9 % on some of the dev pool's
    clips). Tuned on the dev pool's seeds 0-2 (true floor, exact camera), seeds 3-5
    held out (docs/results.md, "Body shape").
    """

    init_sigma: float = 0.02
    sys_sigma: float = 0.01
    corr_frames: float = 5.0
    z: float = 0.5
    heavy: float = 0.5
    min_rays: int = 3

    def sigma(self, rd: "RayDepth") -> float:
        n_ind = max(rd.frames / self.corr_frames, 1.0)
        return float(np.sqrt(self.sys_sigma**2 + 0.5 * np.pi * rd.log_mad**2 / n_ind))

    def applied(self, rd: "RayDepth") -> float:
        """The depth factor to divide the 2D bone factors by (1: nothing applied)."""
        s = self.sigma(rd)
        lk = float(np.log(rd.factor))
        lk = float(np.sign(lk)) * max(abs(lk) - self.z * s, 0.0)
        p = self.init_sigma**2 + self.heavy * lk**2
        return float(np.exp(lk * p / (p + s**2)))


def _lowest_foot_y(feet: torch.Tensor) -> torch.Tensor:
    """(T,2) y (m) of each foot's lowest point; ``feet`` (T,4,3): left toe, left heel, right toe, right heel."""
    y = feet[..., 1]
    return torch.stack((torch.minimum(y[:, 0], y[:, 1]), torch.minimum(y[:, 2], y[:, 3])), -1)


def _rows(seq, body, rows: np.ndarray, betas: Optional[torch.Tensor] = None):
    dt, dev = body.dtype, body.device

    def arr(k):
        return torch.as_tensor(np.asarray(getattr(seq, k))[rows], dtype=dt, device=dev)

    b = None if betas is None else torch.as_tensor(betas).reshape(1, -1).to(dt).expand(len(rows), -1)
    with torch.no_grad():
        return body(arr("global_orient"), arr("body_pose"), arr("transl"), b)


def _camera_rows(seq, idx: np.ndarray):
    """The camera at frames ``idx`` and every frame's keypoints, float64: ``R`` (n,3,3) and ``t`` (n,3) world to
    camera, ``K`` (n,3,3), the camera centres ``c`` (n,3, world, m), ``kp`` (T,17,2, px) and ``conf`` (T,17; ones
    where the input has none). One place for the rays of :func:`ray_depth_factor` and of ``shape_parallax``."""
    idx = np.asarray(idx)
    R = np.asarray(seq.R_w2c, np.float64)[idx]
    t = np.asarray(seq.t_w2c, np.float64)[idx]
    K = np.asarray(seq.K, np.float64)
    K = K[idx] if K.ndim == 3 else np.broadcast_to(K, (len(idx), 3, 3))
    kp = np.asarray(seq.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if seq.kp2d_conf is None else np.asarray(seq.kp2d_conf, np.float64)
    return R, t, K, camera_centres(R, t), kp, conf


def ray_depth_factor(seq, body, idx: np.ndarray, betas: Optional[torch.Tensor] = None, min_conf: float = 0.5,
                     speed: float = 0.25, min_frames: int = 10, min_share: float = 0.1,
                     min_down_deg: float = 5.0, ground_y: float = 0.0, feet: str = "lower",
                     pitch_weight: float = 0.0, frame_size: Optional[np.ndarray] = None,
                     still: str = "image") -> RayDepth:
    """The init's depth error from planted-foot rays meeting the floor y = ``ground_y`` (m, world; module docstring).

    ``betas``: the body posed with the init (None: the mean shape; the caller passes its 2D estimate, whose
    ankle height and leg swing are nearer the subject's). A foot of a frame of ``idx`` counts where it is planted:
    its ankle keypoint (confidence ≥ ``min_conf``) moves slower than ``speed`` m/s in the image (pixels to
    metres at the init's ankle depth; the 2D keypoints are steadier than an init's depth; ``still="world"``: against
    where its ray's floor point projects in the next frame, so that a moving camera's planted feet count,
    :func:`_ankle_speed`) and its ray points
    at least ``min_down_deg`` below the horizon; ``feet="lower"``: only the lower foot of each frame (as before),
    ``"both"``: every planted foot. The ray meets the plane at the posed body's ankle height above that foot's
    lowest point (heel or toe); the factor is the median of init ankle depth / that depth, weighted by
    tan(ray angle below the horizon)^``pitch_weight`` (a steep ray's depth is less sensitive to the camera's pitch
    and the floor's height). ``factor`` 1
    and a ``reason`` where there are fewer than ``min_frames`` such foot-frames or ``min_share`` of ``idx``.

    ``frame_size`` (len(idx),): the 2D size factor of each frame of ``idx`` (the bones' detected / projected
    lengths, each over its own median; NaN where unmeasured). The rays measure the init's depth only where a foot
    is planted and still in the image, and an HMR's depth error drifts over the sequence (the GVHMR-like init's:
    over ~20 frames): where a moving camera lets the feet be still only at the clip's ends, the rays see the ends'
    depth error, the bone factors every frame's (seed 5's worst task: x1.024 at the rays' frames, x1.049 over all).
    The subject's size is the same in every frame, so the 2D size factor's variation is the init's depth's: the
    factor is carried from the rays' frames to all of them by the ratio of its median over all frames to its median
    at the rays' frames (``transport``; the size factor smoothed over :data:`TRANSPORT_SIGMA_FRAMES`).
    """
    res = RayDepth()
    T = seq.num_frames
    if seq.kp2d is None or T < 2:
        res.reason = "no 2D keypoints"
        return res
    f, down, rows = _planted_ray_factors(seq, body, idx, betas, min_conf, speed, min_down_deg, ground_y, feet,
                                         still)
    need = int(max(min_frames, np.ceil(min_share * len(idx))))
    if f.size < need:
        res.reason = f"{int(f.size)} frames with a planted foot whose ray meets the floor (need {need})"
        return res
    w = (down / np.sqrt(np.maximum(1.0 - down**2, 1e-12))) ** float(pitch_weight)
    res.factor, res.frames = _weighted_median(f, w), int(f.size)
    q1, q3 = np.percentile(f, [25, 75])
    res.spread = float(q3 - q1)
    res.log_mad = float(1.4826 * np.median(np.abs(np.log(f) - np.log(res.factor))))
    if frame_size is not None:  # after the rays' own scatter: the transport moves them all alike
        step = float(np.median(np.diff(idx))) if len(idx) > 1 else 1.0  # frames per row of idx
        res.transport = _transport(np.asarray(frame_size, np.float64), rows, TRANSPORT_SIGMA_FRAMES / max(step, 1.0))
        res.factor *= res.transport
    return res


#: the 2D size factor is smoothed over this many frames (Gaussian σ) before it carries the rays' factor: well under
#: an HMR's depth drift (the benchmark's GVHMR-like init: ~20 frames), over the per-frame scatter of the bones
TRANSPORT_SIGMA_FRAMES = 3.0


def _smoothed(g: np.ndarray, sigma_rows: float) -> np.ndarray:
    """``g`` smoothed by a Gaussian of ``sigma_rows`` over its finite entries (normalised convolution); NaN stays
    NaN."""
    from scipy.ndimage import gaussian_filter1d

    ok = np.isfinite(g)
    if sigma_rows <= 0 or not ok.any():
        return g
    num = gaussian_filter1d(np.where(ok, g, 0.0), sigma_rows, mode="nearest")
    den = gaussian_filter1d(ok.astype(np.float64), sigma_rows, mode="nearest")
    return np.where(ok, num / np.maximum(den, 1e-12), np.nan)


def _transport(g: np.ndarray, rows: np.ndarray, sigma_rows: float = 0.0) -> float:
    """median of the finite ``g`` (smoothed over ``sigma_rows``) / its median over the rays' ``rows`` (one per ray,
    as the rays are counted); 1 where either is unmeasured."""
    g = _smoothed(g, sigma_rows)
    at = g[rows]
    at, ok = at[np.isfinite(at)], g[np.isfinite(g)]
    if at.size == 0 or ok.size == 0:
        return 1.0
    k = float(np.median(ok) / np.median(at))
    return k if np.isfinite(k) and k > 0 else 1.0


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The median of ``x`` weighted by ``w`` (equal weights: np.median's, as the rule always was)."""
    if np.allclose(w, w[0]):
        return float(np.median(x))
    o = np.argsort(x)
    c = np.cumsum(w[o])
    return float(x[o][np.searchsorted(c, 0.5 * c[-1])])


def _planted_ray_factors(seq, body, idx, betas, min_conf, speed, min_down_deg, ground_y, feet, still="image",
                         detail: Optional[dict] = None):
    """(init ankle depth / the floor's depth, sine of the ray's angle below the horizon, the row of ``idx``), one per
    planted foot-frame of :func:`ray_depth_factor` (``still``: its planted test, :func:`_ankle_speed`).

    ``detail``: a dict filled, ray by ray in the same order, with ``side`` (0 left, 1 right), ``ankle_h`` (the posed
    ankle's height above that foot's lowest point, m: where the ray meets the floor) and ``camera_h`` (the camera
    centre's height above the floor, m), for benchmarks/shape_diagnose.py."""
    T = seq.num_frames
    nxt = np.minimum(idx + 1, T - 1)
    out = _rows(seq, body, idx, betas)
    low = _lowest_foot_y(out.feet).double().cpu().numpy()  # (n,2)
    lower = np.argmin(low, axis=1)
    n = len(idx)
    ankles = out.coco17[:, list(ANKLES)].double().cpu().numpy()  # (n,2,3) world
    R, t, K, c, kp, conf = _camera_rows(seq, idx)
    fs, downs, rows = [], [], []
    for side in (0, 1):
        ank = ankles[:, side]
        ank_h = ank[:, 1] - low[:, side]  # ankle above the foot's lowest point (m)
        z_init = world_to_camera(ank, R, t)[:, 2]
        j = ANKLES[side]
        uv, uv1 = kp[idx, j], kp[nxt, j]
        ok = (conf[idx, j] >= min_conf) & (conf[nxt, j] >= min_conf) & (nxt > idx) & np.isfinite(uv).all(-1)
        ok &= np.isfinite(uv1).all(-1) & (z_init > 0.1)
        if feet != "both":
            ok &= lower == side
        d_cam = np.einsum("tij,tj->ti", np.linalg.inv(K), np.concatenate((uv, np.ones((n, 1))), -1))  # z = 1
        d_w = np.einsum("tji,tj->ti", R, d_cam)  # world direction of the ray (R_w2c^T d)
        down = -d_w[:, 1] / np.linalg.norm(d_w, axis=-1)
        ok &= down > np.sin(np.deg2rad(min_down_deg))
        # the camera-space depth where the ray meets the plane at the ankle's height above the floor
        lam = (float(ground_y) + ank_h - c[:, 1]) / np.where(ok, d_w[:, 1], -1.0)
        ok &= lam > 0.1
        v = _ankle_speed(seq, nxt, uv, uv1, (nxt - idx, z_init, K[:, 0, 0]), c + np.where(ok, lam, 0.0)[:, None] * d_w,
                         still)
        ok &= v < speed
        fs.append(z_init[ok] / lam[ok])
        downs.append(down[ok])
        rows.append(np.flatnonzero(ok))
        if detail is not None:
            for k, v in (("side", np.full(int(ok.sum()), side)), ("ankle_h", ank_h[ok]),
                         ("camera_h", c[ok, 1] - float(ground_y))):
                detail.setdefault(k, []).append(v)
    if detail is not None:
        detail.update({k: np.concatenate(v) for k, v in detail.items()})
    return np.concatenate(fs), np.concatenate(downs), np.concatenate(rows)


def _ankle_speed(seq, nxt, uv, uv1, step, p_floor, still):
    """(n,) m/s: the ankle keypoint's speed in the image from ``uv`` to ``uv1`` (at frames ``nxt``), in metres at the
    init's ankle depth (``step``: the frames between them, that depth (m), the focal length (px)).

    ``still="image"``: the keypoint's own motion (a foot still in the world is still in the image only where the
    camera is); ``"world"``: its motion against where the floor point its ray met (``p_floor`` (n,3), world)
    projects at ``nxt`` by the camera there, so that a planted foot is still whatever the camera's motion (with a
    static camera the same test, up to rounding)."""
    ref = uv
    if still == "world":
        pc = world_to_camera(p_floor, np.asarray(seq.R_w2c, np.float64)[nxt], np.asarray(seq.t_w2c, np.float64)[nxt])
        K = np.asarray(seq.K, np.float64)
        K1 = K[nxt] if K.ndim == 3 else np.broadcast_to(K, (len(nxt), 3, 3))
        ref = np.einsum("tij,tj->ti", K1, pc / np.where(pc[:, 2:] > 1e-6, pc[:, 2:], np.nan))[:, :2]
    elif still != "image":
        raise ValueError(f"still must be 'image' or 'world', not {still!r}")
    px = np.linalg.norm(uv1 - ref, axis=-1)
    return np.where(np.isfinite(px), px, np.inf) / np.maximum(step[0], 1) * float(seq.fps) * step[1] / step[2]


def floor_depth(seq, body, idx: np.ndarray, from_roots: bool, betas=None, ground_y: float = 0.0,
                **rays) -> Optional[RayDepth]:
    """:func:`ray_depth_factor` for a camera that is not recovered from the roots; None for one that is.
    ``rays``: its ``feet``, ``pitch_weight``, ``frame_size``."""
    return None if from_roots else ray_depth_factor(seq, body, idx, betas, ground_y=ground_y, **rays)


__all__ = ["RayDepth", "FloorRule", "ray_depth_factor", "floor_depth", "ANKLES"]
