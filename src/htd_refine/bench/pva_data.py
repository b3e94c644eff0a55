"""PVA-Net training / evaluation data synthesized from retargeted motion capture.

The network (``htd_refine.cues``) never imports this module: :func:`htd_refine.cues.train.train`
takes any *window source* (an object with ``batch(step)`` and ``windows(n, stream)``);
:class:`FilmBank` is the one built here.

**Filming a clip** (:func:`film_clip`, one :class:`~htd_refine.bench.retarget.GroundTruth`):

1. augment the COCO-17 world joints (:func:`augment_bones`): the whole body scaled by
   U(0.85, 1.15) about its starting floor point, and with probability 1/2 each limb segment
   scaled by U(0.9, 1.1) about its parent (Bandai's actors were proportion-aligned);
2. a random virtual camera (:func:`htd_refine.bench.scenes.make_scene`: static tripod or
   hand-held phone, phone intrinsics);
3. detector-like 2D keypoints (:func:`htd_refine.bench.cues_sim.simulate_kp2d`: correlated +
   white error, outlier runs, occlusions, left/right swaps, confidence from the error), the
   error level ×U(0.6, 1.6) and the occlusion rate ×U(0.5, 2) per filming;
4. the box from the noisy keypoints (:func:`htd_refine.cues.boxes.bbox_from_keypoints`, the
   rule inference uses), inputs ``kp_feat`` and ``kp_conf``;
5. a simulated HMR initialization of the same clip and camera (:mod:`htd_refine.bench.simulate`,
   TRAM-like / GVHMR-like / Human3R-like) and its camera-space COCO-17 joints
   (``R_w2c · J_w + t_w2c`` with the camera the method believes in), as at inference; with
   bone augmentation the init's *error* (init − GT, camera frame) is added to the augmented
   GT, so init and keypoints describe the same body. Features: :func:`htd_refine.cues.features.init_features`;
6. targets: the GT projection in box-normalized coordinates (``kp2d``), and the camera-space
   COCO-17 velocity (m/s, eq. 3) and acceleration (m/s², eq. 4) at the clip's fps (30).

**Windows** (:func:`crop`) are L-frame slices of a filmed clip (shorter clips padded, ``valid``
marks real frames); a window's vel frame 0 and acc frames 0, L−1 are NaN (the network cannot
know them), features are sliced from the whole clip (as at inference).

Filming is the expensive part (camera, noise, HMR simulation, forward kinematics), slicing is
free, so :class:`FilmBank` films every clip ``films`` times up front and draws windows from the
bank: the network gets the CPU. Everything is drawn from ``numpy.random.default_rng``
seeded by (seed, clip, filming) and (seed, step): a bank and its batches are pure functions
of (pool, config, seed), so training resumes exactly.
"""
from __future__ import annotations

import sys
import time
import zlib
from dataclasses import dataclass, field, replace
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from ..conventions import world_to_camera
from ..cues.boxes import bbox_from_keypoints
from ..cues.features import camera_features, init_features, stabilised_dynamics
from ..cues.pva.encoders import make_keypoint_features
from .cues_sim import Kp2dNoise, camera_dynamics, simulate_kp2d
from .scenes import make_scene

#: COCO-17 kinematic tree for bone augmentation: parent of each keypoint; -1 = hip centre
#: (hips), -2 = shoulder centre (shoulders, nose). The shoulder centre hangs off the hip centre.
COCO_PARENTS = (-2, 0, 0, 1, 2, -2, -2, 5, 6, 7, 8, -1, -1, 11, 12, 13, 14)
#: Segment groups sharing one scale factor (left and right alike: people are near-symmetric).
COCO_SEGMENT_GROUPS = ((1, 2, 3, 4), (0,), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16))
_TOPO = (11, 12, 13, 14, 15, 16, 0, 5, 6, 1, 2, 7, 8, 3, 4, 9, 10)  # parents before children


@dataclass
class WindowConfig:
    """How clips are filmed and windows cut (defaults = the shipped model's training)."""

    window: int = 96
    min_frames: int = 16
    static_prob: float = 0.5
    body_scale: tuple[float, float] = (0.85, 1.15)
    limb_scale: tuple[float, float] = (0.9, 1.1)
    limb_prob: float = 0.5
    jitter_scale: tuple[float, float] = (0.2, 1.6)  # 0.2: easy video (GVHMR demos, ViTPose-H); 1.6: hard
    occlusion_scale: tuple[float, float] = (0.5, 2.0)
    augment: bool = True
    #: simulated initializations and their shares (keys of :data:`htd_refine.bench.simulate.MODELS`)
    init_models: tuple[tuple[str, float], ...] = (("tram", 0.45), ("gvhmr", 0.45), ("human3r", 0.10))
    with_init: bool = True
    #: camera regimes of :mod:`htd_refine.bench.scenes` and their shares; empty = the historic
    #: static / moving draw (``static_prob``), which the shipped model was trained on
    regimes: tuple[tuple[str, float], ...] = ()
    #: the camera stream (``cam_feat``, :func:`htd_refine.cues.features.camera_features`) from the
    #: camera the simulated initialization carries (the one the optimiser refines with)
    camera_stream: bool = False
    #: "camera" targets (the paper's) or "stabilised" ones (camera motion removed; cues.features)
    dyn_frame: str = "camera"

    def to_dict(self) -> dict:
        def plain(v):
            return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v

        return {k: plain(v) for k, v in self.__dict__.items()}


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


_BODIES: dict = {}


def _body(family: str):
    if family not in _BODIES:
        from ..body.skeleton import SkeletonBody

        _BODIES[family] = SkeletonBody(family=family)
    return _BODIES[family]


def init_joints_cam(gt, scene, model_name: str, rng: np.random.Generator, with_camera: bool = False):
    """Camera-space COCO-17 joints (T,17,3) m of a simulated ``model_name`` initialization of ``gt``
    (and, with ``with_camera``, the camera it carries: R_w2c (T,3,3), t_w2c (T,3) m)."""
    from ..body import pose_sequence
    from .simulate import MODELS, simulate

    body = _body(gt.family)
    seq = simulate(gt, scene, MODELS[model_name](), rng, body)
    cw = pose_sequence(body, seq).coco17.detach().cpu().double().numpy()
    R, t = seq.R_w2c.astype(np.float64), seq.t_w2c.astype(np.float64)
    j = world_to_camera(cw, R, t)
    return (j, R, t) if with_camera else j


def film_clip(gt, rng: np.random.Generator, cfg: WindowConfig = WindowConfig(), kind: Optional[str] = None,
              noise: Optional[Kp2dNoise] = None) -> dict:
    """Film the whole clip once (see module doc). Returns full-clip NumPy arrays:

    kp_feat (T,17,4), kp_conf (T,17), kp2d (T,17,2) box-normalized GT, kp2d_weight (T,17),
    vel (T,17,3) m/s, acc (T,17,3) m/s² (camera frame, NaN where undefined), init_feat
    (T,17,7) or absent, and for evaluation kp_px / kp_gt_px (T,17,2) px, bbox_center (T,2),
    bbox_scale (T,), K (T,3,3), joints_cam (T,17,3) m, init_cam (T,17,3) m, kind, init_model, fps.
    """
    coco_gt = np.asarray(gt.coco17, np.float64)
    coco = augment_bones(coco_gt, rng, cfg) if cfg.augment else coco_gt
    pelvis = 0.5 * (coco[:, 11] + coco[:, 12])
    if kind is None and cfg.regimes:
        names = [k for k, _ in cfg.regimes]
        pr = np.array([w for _, w in cfg.regimes], np.float64)
        kind = names[int(rng.choice(len(names), p=pr / pr.sum()))]
    kind = kind or ("static" if rng.random() < cfg.static_prob else "moving")
    scene = make_scene(kind, pelvis, coco, gt.fps, rng)
    noise = noise or Kp2dNoise()
    if cfg.augment:
        js = rng.uniform(*cfg.jitter_scale)
        noise = replace(noise, inlier_px=noise.inlier_px * js, corr_px=noise.corr_px * js,
                        occlusions_per_s=noise.occlusions_per_s * rng.uniform(*cfg.occlusion_scale))
    kp, conf, uv = simulate_kp2d(coco, scene.R_w2c, scene.t_w2c, scene.K, scene.image_size, gt.fps, rng, noise)
    center, side = bbox_from_keypoints(kp, conf, gt.fps)
    R, t = scene.R_w2c.astype(np.float64), scene.t_w2c.astype(np.float64)
    coco_cam = world_to_camera(coco, R, t)
    vel, acc = camera_dynamics(coco_cam, gt.fps)
    K = scene.K.astype(np.float32)
    feat = make_keypoint_features(torch.from_numpy(kp)[None], torch.from_numpy(center)[None],
                                  torch.from_numpy(side)[None], torch.from_numpy(K)[None])[0].numpy()
    out = {
        "kp_feat": feat.astype(np.float32),
        "kp_conf": conf,
        "kp2d": ((uv - center[:, None]) / side[:, None, None]).astype(np.float32),
        "kp2d_weight": (coco_cam[..., 2] > 0.1).astype(np.float32),
        "vel": vel.astype(np.float32),
        "acc": acc.astype(np.float32),
        "kp_px": kp,
        "kp_gt_px": uv,
        "bbox_center": center,
        "bbox_scale": side,
        "K": K,
        "joints_cam": coco_cam.astype(np.float32),
        "kind": kind,
        "fps": float(gt.fps),
        "frames": int(gt.num_frames),
        "image_size": tuple(scene.image_size),
    }
    if cfg.with_init:
        names = [m for m, _ in cfg.init_models]
        p = np.array([w for _, w in cfg.init_models], np.float64)
        name = names[int(rng.choice(len(names), p=p / p.sum()))]
        init_gt, Rb, tb = init_joints_cam(gt, scene, name, rng, with_camera=True)
        coco_cam_gt = world_to_camera(coco_gt, R, t)
        init_cam = coco_cam + (init_gt - coco_cam_gt)  # the init's error, on the augmented body
        out["init_cam"] = init_cam.astype(np.float32)
        stab = cfg.dyn_frame == "stabilised"
        out["init_feat"] = init_features(init_cam, gt.fps, Rb, tb) if stab else init_features(init_cam, gt.fps)
        out["init_model"] = name
        out["R_est"], out["t_est"] = Rb.astype(np.float32), tb.astype(np.float32)
        if cfg.camera_stream:
            out["cam_feat"] = camera_features(Rb, tb, init_cam, gt.fps)
        if stab:  # targets: the true motion, the true camera's own motion removed
            vs, as_ = stabilised_dynamics(coco_cam, R, t, gt.fps)
            out["vel_cam"], out["acc_cam"] = out["vel"], out["acc"]
            out["vel"], out["acc"] = vs.astype(np.float32), as_.astype(np.float32)
    return out


#: Per-frame arrays of a film / window.
FRAME_KEYS = (
    "kp_feat",
    "kp_conf",
    "kp2d",
    "kp2d_weight",
    "vel",
    "acc",
    "init_feat",
    "cam_feat",
    "kp_px",
    "kp_gt_px",
    "bbox_center",
    "bbox_scale",
    "K",
    "joints_cam",
    "init_cam",
    "R_est",
    "t_est",
    "vel_cam",
    "acc_cam",
)
TRAIN_KEYS = ("kp_feat", "kp_conf", "valid", "kp2d", "kp2d_weight", "vel", "acc")
_FILL = {
    "vel": np.nan,
    "acc": np.nan,
    "vel_cam": np.nan,
    "acc_cam": np.nan,
    "kp_px": np.nan,
    "kp_gt_px": np.nan,
    "joints_cam": np.nan,
    "init_cam": np.nan,
    "bbox_scale": 1.0,
}


def crop(film: dict, start: int, L: int, keys: Sequence[str] = FRAME_KEYS) -> dict:
    """Window of ``L`` frames from ``start`` (padded if the clip is shorter); see module doc."""
    T = film["frames"]
    n = min(L, T - start)
    out = {}
    for k in keys:
        if k not in film:
            continue
        x = film[k][start : start + n]
        if n < L:
            pad = np.full((L, *x.shape[1:]), _FILL.get(k, 0.0), dtype=x.dtype)
            pad[:n] = x
            x = pad
        elif k in ("vel", "acc"):
            x = x.copy()
        out[k] = x
    if "vel" in out:
        out["vel"][0] = np.nan
    if "acc" in out:
        out["acc"][0] = np.nan
        out["acc"][n - 1] = np.nan
    valid = np.zeros(L, bool)
    valid[:n] = True
    out.update(valid=valid, frames=n, kind=film.get("kind"))
    return out


def synthesize_window(
    gt,
    rng: np.random.Generator,
    cfg: WindowConfig = WindowConfig(),
    start: Optional[int] = None,
    kind: Optional[str] = None,
    noise: Optional[Kp2dNoise] = None,
) -> dict:
    """One window of ``cfg.window`` frames of ``gt`` filmed once (``start`` None = random)."""
    film = film_clip(gt, rng, cfg, kind, noise)
    n = min(cfg.window, gt.num_frames)
    s = int(rng.integers(0, gt.num_frames - n + 1)) if start is None else int(start)
    return crop(film, s, cfg.window)


def collate(windows: Sequence[dict], keys: Sequence[str] = TRAIN_KEYS) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([w[k] for w in windows])) for k in keys if k in windows[0]}


def pooled_targets(windows: Sequence[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (N,17,3) m/s and acceleration (N,17,3) m/s² samples of real frames (NaN where undefined)."""
    v = np.concatenate([w["vel"][w["valid"]] for w in windows])
    a = np.concatenate([w["acc"][w["valid"]] for w in windows])
    return v, a


@dataclass
class FilmBank:
    """Window source for :func:`htd_refine.cues.train.train`: every clip filmed ``films`` times.

    ``batch(step)`` draws ``batch_size`` (film, start) pairs from ``default_rng([seed, step])``,
    films with probability proportional to their length (every second of mocap counts alike).
    ``windows(n, stream)`` gives ``n`` windows of a separate stream (statistics, validation).
    ``synth_seconds`` is the wall time spent filming (reported apart from the network's).
    """

    pool: Sequence
    batch_size: int = 8
    seed: int = 0
    cfg: WindowConfig = field(default_factory=WindowConfig)
    films: int = 4
    progress: bool = True

    refresh_pool: Optional[Callable[[], Sequence]] = None

    def __post_init__(self):
        pool = list(self.pool)
        self.pool, self.bank, self._names = [], [], set()
        self.synth_seconds = self.synth_cpu_seconds = 0.0
        self.extend(pool)
        if not self.bank:
            raise ValueError(f"no clip with at least {self.cfg.min_frames} frames in the pool")
        self.init_feat_dim = int(self.bank[0]["init_feat"].shape[-1]) if self.cfg.with_init else 0

    @staticmethod
    def _key(g) -> str:
        return f"{getattr(g, 'source', '')}|{g.name}"

    def extend(self, pool: Sequence) -> int:
        """Film the clips of ``pool`` not in the bank yet (``films`` times each); returns how many were added.

        A clip's films are seeded by (seed, CRC-32 of its source and name, filming), so a clip is
        filmed alike whatever else is in the bank and in whichever order clips arrive.
        """
        keys = (
            ("kp_feat", "kp_conf", "kp2d", "kp2d_weight", "vel", "acc")
            + (("init_feat",) if self.cfg.with_init else ())
            + (("cam_feat",) if self.cfg.camera_stream else ())
        )
        new = [g for g in pool if g.num_frames >= self.cfg.min_frames and self._key(g) not in self._names]
        t0, cpu0 = time.perf_counter(), time.process_time()
        last = t0
        for i, g in enumerate(new):
            cid = zlib.crc32(self._key(g).encode())
            for f in range(self.films):
                film = film_clip(g, np.random.default_rng([self.seed, cid, f]), self.cfg)
                self.bank.append({**{k: film[k] for k in keys}, "frames": film["frames"]})
            self._names.add(self._key(g))
            self.pool.append(g)
            now = time.perf_counter()
            if self.progress and now - last > 10:
                last = now
                print(f"film bank: {i + 1}/{len(new)} new clips filmed, {now - t0:.0f} s", file=sys.stderr, flush=True)
        self.synth_seconds += time.perf_counter() - t0
        self.synth_cpu_seconds += time.process_time() - cpu0
        self.frames = int(sum(b["frames"] for b in self.bank))
        lengths = np.array([b["frames"] for b in self.bank], np.float64)
        self.p = lengths / max(lengths.sum(), 1.0)
        return len(new)

    def refresh(self) -> int:
        """Add the clips ``refresh_pool()`` returns that are new (called by the trainer at checkpoints)."""
        if self.refresh_pool is None:
            return 0
        n = self.extend(self.refresh_pool())
        if n and self.progress:
            print(
                f"film bank: +{n} clips, now {len(self.pool)} clips / {self.frames} filmed frames",
                file=sys.stderr,
                flush=True,
            )
        return n

    def _draw(self, rng: np.random.Generator, n: int) -> list[dict]:
        L = self.cfg.window
        out = []
        for i in rng.choice(len(self.bank), size=n, p=self.p):
            b = self.bank[i]
            s = int(rng.integers(0, max(1, b["frames"] - L + 1)))
            out.append(crop(b, s, L))
        return out

    def batch(self, step: int) -> dict[str, torch.Tensor]:
        keys = (
            TRAIN_KEYS
            + (("init_feat",) if self.cfg.with_init else ())
            + (("cam_feat",) if self.cfg.camera_stream else ())
        )
        return collate(self._draw(np.random.default_rng([self.seed, int(step)]), self.batch_size), keys)

    def windows(self, n: int, stream: int = 0) -> list[dict]:
        return self._draw(np.random.default_rng([self.seed, 1 << 40, int(stream)]), n)

    def describe(self) -> dict:
        return {
            "clips": len(self.pool),
            "clip_frames": int(sum(g.num_frames for g in self.pool)),
            "films_per_clip": self.films,
            "filmed_frames": self.frames,
            "synth_seconds": round(self.synth_seconds, 1),
            "synth_cpu_seconds": round(self.synth_cpu_seconds, 1),
            "window_config": self.cfg.to_dict(),
        }


__all__ = [
    "WindowConfig",
    "FilmBank",
    "film_clip",
    "crop",
    "synthesize_window",
    "augment_bones",
    "init_joints_cam",
    "collate",
    "pooled_targets",
    "COCO_PARENTS",
    "TRAIN_KEYS",
    "FRAME_KEYS",
]
