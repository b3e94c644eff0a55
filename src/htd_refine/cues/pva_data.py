"""PVA-Net training windows synthesized from retargeted motion capture.

One window (L frames) of one :class:`~htd_refine.bench.retarget.GroundTruth`:

1. crop L frames (shorter clips are padded; ``valid`` marks real frames);
2. augment the COCO-17 world joints (:func:`augment_bones`): the whole body scaled by
   U(0.85, 1.15) about its starting floor point, and with probability 1/2 each limb
   segment scaled by U(0.9, 1.1) about its parent (Bandai's actors were proportion-aligned,
   so without this the network would learn one body shape);
3. film it with a random virtual camera (:func:`htd_refine.bench.scenes.make_scene`, static
   tripod or hand-held phone, phone intrinsics);
4. detector-like 2D keypoints (:func:`htd_refine.bench.cues_sim.simulate_kp2d`: Gaussian
   jitter, outliers, occlusion runs with low confidence), the noise level itself randomized
   per window (×U(0.6, 1.6) jitter, ×U(0.5, 2) occlusion rate);
5. a bounding box from the noisy keypoints (:func:`bbox_from_keypoints`), inputs
   ``kp_feat`` (:func:`~htd_refine.cues.pva.make_keypoint_features`) and ``kp_conf``;
6. targets: the GT projection in the same box-normalized coordinates (``kp2d``), and the
   camera-space COCO-17 velocity (m/s, eq. 3) and acceleration (m/s², eq. 4) at the clip's
   fps (30), NaN where undefined (vel frame 0, acc frames 0 and L-1, padding).

Everything is drawn from ``numpy.random.default_rng([seed, index])``: window ``index`` of a
stream is a pure function of (pool, seed, index), so training resumes exactly and two
runs with one seed see identical data.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from ..bench.cues_sim import Kp2dNoise, camera_dynamics, simulate_kp2d
from ..bench.scenes import make_scene
from .pva.encoders import make_keypoint_features

#: COCO-17 kinematic tree for bone augmentation: parent of each keypoint; -1 = hip centre
#: (hips), -2 = shoulder centre (shoulders, nose). The shoulder centre hangs off the hip centre.
COCO_PARENTS = (-2, 0, 0, 1, 2, -2, -2, 5, 6, 7, 8, -1, -1, 11, 12, 13, 14)
#: Segment groups sharing one scale factor (left and right alike: people are near-symmetric).
COCO_SEGMENT_GROUPS = ((1, 2, 3, 4), (0,), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16))
_TOPO = (11, 12, 13, 14, 15, 16, 0, 5, 6, 1, 2, 7, 8, 3, 4, 9, 10)  # parents before children

#: Keypoints below this confidence do not shape the bounding box.
BBOX_MIN_CONF = 0.3
#: Box side = this × the larger extent of the confident keypoints (GVHMR/ViTPose-like crop).
BBOX_ENLARGE = 1.2
#: Temporal Gaussian smoothing of box centre and size, frames.
BBOX_SMOOTH_FRAMES = 3.0


@dataclass
class WindowConfig:
    """How windows are synthesized (defaults = the shipped model's training)."""

    window: int = 96
    min_frames: int = 16
    static_prob: float = 0.5
    body_scale: tuple[float, float] = (0.85, 1.15)
    limb_scale: tuple[float, float] = (0.9, 1.1)
    limb_prob: float = 0.5
    jitter_scale: tuple[float, float] = (0.6, 1.6)
    occlusion_scale: tuple[float, float] = (0.5, 2.0)
    augment: bool = True

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def augment_bones(coco: np.ndarray, rng: np.random.Generator, cfg: WindowConfig) -> np.ndarray:
    """Bone-length augmentation of COCO-17 world joints (T,17,3) m (y-up, floor y=0); see module doc."""
    hip_c = 0.5 * (coco[:, 11] + coco[:, 12])
    sh_c = 0.5 * (coco[:, 5] + coco[:, 6])
    out = coco.copy()
    if rng.random() < cfg.limb_prob:
        s = np.ones(17)
        for g in COCO_SEGMENT_GROUPS:
            s[list(g)] = rng.uniform(*cfg.limb_scale)
        s_torso = rng.uniform(*cfg.limb_scale)
        new_sh = hip_c + s_torso * (sh_c - hip_c)
        for j in _TOPO:
            p = COCO_PARENTS[j]
            old_p = hip_c if p == -1 else sh_c if p == -2 else coco[:, p]
            new_p = hip_c if p == -1 else new_sh if p == -2 else out[:, p]
            out[:, j] = new_p + s[j] * (coco[:, j] - old_p)
    k = rng.uniform(*cfg.body_scale)
    c = np.array([hip_c[0, 0], 0.0, hip_c[0, 2]])
    return c + k * (out - c)


def bbox_from_keypoints(kp: np.ndarray, conf: np.ndarray, min_conf: float = BBOX_MIN_CONF,
                        enlarge: float = BBOX_ENLARGE, smooth_frames: float = BBOX_SMOOTH_FRAMES
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame square box from 2D keypoints (T,17,2) px: centre (T,2) px, side (T,) px.

    Only keypoints with ``conf >= min_conf`` count (all, if a frame has fewer than 2); frames
    with nothing finite take the nearest good frame. Centre and side are smoothed over time,
    like the detector tracks HMR methods use, so the box does not add its own jitter.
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
    if smooth_frames > 0 and T > 1:
        center = gaussian_filter1d(center, smooth_frames, axis=0, mode="nearest")
        side = gaussian_filter1d(side, smooth_frames, axis=0, mode="nearest")
    return center.astype(np.float32), side.astype(np.float32)


def synthesize_window(gt, rng: np.random.Generator, cfg: WindowConfig = WindowConfig(),
                      start: Optional[int] = None, kind: Optional[str] = None) -> dict:
    """One training/evaluation window of ``gt`` (see module doc). Returns NumPy arrays:

    kp_feat (L,17,4), kp_conf (L,17), valid (L,) bool, kp2d (L,17,2) box-normalized GT,
    kp2d_weight (L,17), vel (L,17,3) m/s, acc (L,17,3) m/s² (camera frame, NaN where undefined),
    and for evaluation: kp_px (L,17,2) noisy px, kp_gt_px (L,17,2) px, bbox_center (L,2),
    bbox_scale (L,), K (L,3,3), joints_cam (L,17,3) m (camera-space GT joints), kind (str), frames (int).
    """
    L, T = cfg.window, gt.num_frames
    n = min(L, T)
    s = int(rng.integers(0, T - n + 1)) if start is None else int(start)
    coco = np.asarray(gt.coco17[s:s + n], np.float64)
    if cfg.augment:
        coco = augment_bones(coco, rng, cfg)
    pelvis = 0.5 * (coco[:, 11] + coco[:, 12])
    kind = kind or ("static" if rng.random() < cfg.static_prob else "moving")
    scene = make_scene(kind, pelvis, coco, gt.fps, rng)
    noise = Kp2dNoise()
    if cfg.augment:
        noise = replace(noise, inlier_px=noise.inlier_px * rng.uniform(*cfg.jitter_scale),
                        occlusions_per_s=noise.occlusions_per_s * rng.uniform(*cfg.occlusion_scale))
    kp, conf, uv = simulate_kp2d(coco, scene.R_w2c, scene.t_w2c, scene.K, scene.image_size, gt.fps, rng, noise)
    center, side = bbox_from_keypoints(kp, conf)
    coco_cam = np.einsum("tij,tnj->tni", scene.R_w2c, coco) + scene.t_w2c[:, None]
    vel, acc = camera_dynamics(coco_cam, gt.fps)
    feat = make_keypoint_features(torch.from_numpy(kp)[None], torch.from_numpy(center)[None],
                                  torch.from_numpy(side)[None], torch.from_numpy(scene.K.astype(np.float32))[None])[0].numpy()
    kp_n = (uv - center[:, None]) / side[:, None, None]
    w = (coco_cam[..., 2] > 0.1).astype(np.float32)

    def pad(x, fill):
        if n == L:
            return x
        out = np.full((L, *x.shape[1:]), fill, dtype=x.dtype)
        out[:n] = x
        return out

    valid = np.zeros(L, bool)
    valid[:n] = True
    return {
        "kp_feat": pad(feat.astype(np.float32), 0.0), "kp_conf": pad(conf, 0.0), "valid": valid,
        "kp2d": pad(kp_n.astype(np.float32), 0.0), "kp2d_weight": pad(w, 0.0),
        "vel": pad(vel.astype(np.float32), np.nan), "acc": pad(acc.astype(np.float32), np.nan),
        "kp_px": pad(kp, np.nan), "kp_gt_px": pad(uv, np.nan), "bbox_center": pad(center, 0.0),
        "bbox_scale": pad(side, 1.0), "K": pad(scene.K.astype(np.float32), 0.0), "kind": kind, "frames": n,
        "joints_cam": pad(coco_cam.astype(np.float32), np.nan),
    }


TRAIN_KEYS = ("kp_feat", "kp_conf", "valid", "kp2d", "kp2d_weight", "vel", "acc")


class WindowSampler:
    """Deterministic stream of training batches from a GT pool.

    ``batch(step)`` draws clip ``i`` with probability proportional to its length (so every
    second of mocap counts alike) and synthesizes ``batch_size`` windows, all from
    ``default_rng([seed, step])``: a step's batch depends on nothing else.
    """

    def __init__(self, pool: Sequence, batch_size: int, seed: int = 0, cfg: WindowConfig = WindowConfig()):
        self.pool = [g for g in pool if g.num_frames >= cfg.min_frames]
        if not self.pool:
            raise ValueError(f"no clip with at least {cfg.min_frames} frames in the pool")
        self.batch_size, self.seed, self.cfg = batch_size, seed, cfg
        lengths = np.array([g.num_frames for g in self.pool], np.float64)
        self.p = lengths / lengths.sum()

    def windows(self, step: int, n: Optional[int] = None) -> list[dict]:
        rng = np.random.default_rng([self.seed, step])
        idx = rng.choice(len(self.pool), size=n or self.batch_size, p=self.p)
        return [synthesize_window(self.pool[i], rng, self.cfg) for i in idx]

    def batch(self, step: int) -> dict[str, torch.Tensor]:
        return collate(self.windows(step))


class WindowDataset(torch.utils.data.IterableDataset):
    """``IterableDataset`` view of :class:`WindowSampler` (batches from ``start_step`` on)."""

    def __init__(self, sampler: WindowSampler, start_step: int = 0, steps: Optional[int] = None):
        self.sampler, self.start, self.steps = sampler, start_step, steps

    def __iter__(self):
        step = self.start
        while self.steps is None or step < self.start + self.steps:
            yield self.sampler.batch(step)
            step += 1


def collate(windows: Sequence[dict], keys: Sequence[str] = TRAIN_KEYS) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([w[k] for w in windows])) for k in keys}


def pooled_targets(windows: Sequence[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (N,17,3) m/s and acceleration (N,17,3) m/s² samples of real frames (NaN where undefined)."""
    v = np.concatenate([w["vel"][w["valid"]] for w in windows])
    a = np.concatenate([w["acc"][w["valid"]] for w in windows])
    return v, a


__all__ = [
    "WindowConfig", "WindowSampler", "WindowDataset", "synthesize_window", "augment_bones", "bbox_from_keypoints",
    "collate", "pooled_targets", "COCO_PARENTS", "TRAIN_KEYS",
]
