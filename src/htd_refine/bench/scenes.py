"""Virtual cameras filming a retargeted clip: static tripods (RICH-like) and hand-held phones (EMDB-like).

All extrinsics are world-to-camera, OpenCV camera axes (x right, y down, z forward), world
y-up, metres (:mod:`htd_refine.conventions`). Intrinsics are phone-like: focal length =
image diagonal in pixels, principal point at the image centre. Everything is drawn from the
``numpy.random.Generator`` passed in, so a seed fixes the scene.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..conventions import camera_centres, project, world_to_camera

WORLD_UP = np.array([0.0, 1.0, 0.0])


@dataclass
class Scene:
    """A camera over T frames. R_w2c (T,3,3), t_w2c (T,3) metres, K (T,3,3) pixels, image_size (w, h) pixels."""

    R_w2c: np.ndarray
    t_w2c: np.ndarray
    K: np.ndarray
    image_size: tuple[int, int]
    kind: str

    @property
    def centers(self) -> np.ndarray:
        """Camera centres in the world (T,3): ``-R_w2c^T t_w2c``."""
        return camera_centres(self.R_w2c, self.t_w2c)


@dataclass
class StaticCameraConfig:
    """Tripod: distance U(distance_m) from the clip's mean pelvis, height U(height_m), look-at the mean pelvis."""

    distance_m: tuple[float, float] = (3.0, 6.0)
    height_m: tuple[float, float] = (1.2, 1.8)
    portrait_prob: float = 0.0  # RICH is landscape
    min_in_view: float = 0.95
    max_tries: int = 20


@dataclass
class MovingCameraConfig:
    """Hand-held phone walking with the person.

    distance_m: camera-person distance; the camera follows a lagged (``follow_lag_s``) copy of the
        pelvis path at that distance, orbiting slowly (``orbit_deg_per_s`` random-walk rate).
    height_m: camera height; ``bob_m`` vertical walking bob amplitude at ~``bob_hz``.
    look_lag_s: time constant of the look-at target (lagged pelvis).
    shake_deg / shake_m: hand-shake rotation (deg) and translation (m) std, smoothed over
        ``shake_frames`` frames (a few Hz).
    """

    distance_m: tuple[float, float] = (2.5, 4.0)
    height_m: tuple[float, float] = (1.3, 1.7)
    portrait_prob: float = 0.8  # EMDB is mostly portrait phone video
    follow_lag_s: float = 0.5
    look_lag_s: float = 0.25
    orbit_deg_per_s: float = 10.0
    bob_m: float = 0.015
    bob_hz: float = 1.8
    shake_deg: float = 0.4
    shake_m: float = 0.004
    shake_frames: float = 2.0
    min_in_view: float = 0.9
    max_tries: int = 20


def phone_intrinsics(portrait: bool) -> tuple[np.ndarray, tuple[int, int]]:
    """K (3,3) with focal = image diagonal (px), for 1080x1920 (portrait) or 1920x1080 (landscape)."""
    w, h = (1080, 1920) if portrait else (1920, 1080)
    f = float(np.hypot(w, h))
    return np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]], np.float64), (w, h)


def look_at(centers: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (R (T,3,3), t (T,3)) of cameras at ``centers`` looking at ``targets``, no roll, OpenCV axes."""
    f = targets - centers
    f /= np.linalg.norm(f, axis=-1, keepdims=True)
    x = np.cross(f, WORLD_UP)
    x /= np.linalg.norm(x, axis=-1, keepdims=True).clip(1e-8)
    y = np.cross(f, x)  # points down in the world when the camera is level
    R_c2w = np.stack((x, y, f), axis=-1)
    R = np.transpose(R_c2w, (0, 2, 1))
    return R, -np.einsum("tij,tj->ti", R, centers)


def in_view_fraction(points_world: np.ndarray, scene: Scene, margin_px: float = 0.0) -> float:
    """Share of (frame, point) pairs in front of the camera and inside the image (points (T,N,3))."""
    pc = world_to_camera(points_world, scene.R_w2c, scene.t_w2c)
    z = pc[..., 2]
    uv = project(pc, scene.K, 1e-6, full_k=True)
    w, h = scene.image_size
    ok = (
        (z > 0.1)
        & (uv[..., 0] >= margin_px)
        & (uv[..., 0] < w - margin_px)
        & (uv[..., 1] >= margin_px)
        & (uv[..., 1] < h - margin_px)
    )
    return float(ok.mean())


def _rotvec_to_rotmat(v: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(*v.shape[:-1], 3, 3)


def _smooth_noise(rng: np.random.Generator, shape, std: float, frames: float) -> np.ndarray:
    """Gaussian noise low-passed over ``frames`` (Gaussian σ in frames) and rescaled to std ``std``."""
    n = rng.standard_normal(shape)
    if frames > 0:
        n = gaussian_filter1d(n, frames, axis=0, mode="nearest")
        n /= max(n.std(), 1e-12)
    return n * std


def static_camera(
    pelvis: np.ndarray, points: np.ndarray, rng: np.random.Generator, cfg: StaticCameraConfig = StaticCameraConfig()
) -> Scene:
    """A tripod looking at the clip's mean pelvis; retried (farther each time) until ``min_in_view`` of ``points``
    are visible.

    pelvis (T,3), points (T,N,3) (e.g. COCO-17) world metres.
    """
    T = pelvis.shape[0]
    portrait = bool(rng.random() < cfg.portrait_prob)
    K, size = phone_intrinsics(portrait)
    target = pelvis.mean(0)

    def candidates():
        for k in range(cfg.max_tries):
            d = rng.uniform(*cfg.distance_m) * (1.0 + 0.15 * k)
            az = rng.uniform(0, 2 * np.pi)
            c = target + d * np.array([np.sin(az), 0.0, np.cos(az)])
            c[1] = rng.uniform(*cfg.height_m)
            R, t = look_at(c[None], target[None])
            yield Scene(np.repeat(R, T, 0), np.repeat(t, T, 0), np.repeat(K[None], T, 0), size, "static")

    return _first_in_view(candidates(), points, cfg.min_in_view)


def _first_in_view(candidates, points: np.ndarray, min_in_view: float) -> Scene:
    """The first candidate scene that sees ``min_in_view`` of ``points``, else the one that sees most."""
    best = None
    for scene in candidates:
        frac = in_view_fraction(points, scene)
        if best is None or frac > best[0]:
            best = (frac, scene)
        if frac >= min_in_view:
            break
    return best[1]


def _ema(x: np.ndarray, fps: float, tau_s: float) -> np.ndarray:
    """Causal exponential moving average along time (lag ≈ tau_s seconds)."""
    if tau_s <= 0:
        return x.copy()
    a = 1.0 - np.exp(-1.0 / (fps * tau_s))
    out = np.empty_like(x)
    out[0] = x[0]
    for i in range(1, len(x)):
        out[i] = out[i - 1] + a * (x[i] - out[i - 1])
    return out


def moving_camera(
    pelvis: np.ndarray,
    points: np.ndarray,
    fps: float,
    rng: np.random.Generator,
    cfg: MovingCameraConfig = MovingCameraConfig(),
) -> Scene:
    """A hand-held camera following the person (lagged path, slow orbit, bob, hand shake); see
    :class:`MovingCameraConfig`."""
    T = pelvis.shape[0]
    portrait = bool(rng.random() < cfg.portrait_prob)
    K, size = phone_intrinsics(portrait)

    def candidates():
        for k in range(cfg.max_tries):
            d = rng.uniform(*cfg.distance_m) * (1.0 + 0.1 * k)
            h = rng.uniform(*cfg.height_m)
            az0 = rng.uniform(0, 2 * np.pi)
            # Orbit angle: a smooth random walk, so the operator drifts around the subject.
            rate = _smooth_noise(rng, (T,), np.deg2rad(cfg.orbit_deg_per_s), fps * 1.0)
            az = az0 + np.cumsum(rate) / fps
            follow = _ema(pelvis, fps, cfg.follow_lag_s)
            c = follow + d * np.stack((np.sin(az), np.zeros(T), np.cos(az)), -1)
            tt = np.arange(T) / fps
            c[:, 1] = h + cfg.bob_m * np.sin(2 * np.pi * cfg.bob_hz * tt + rng.uniform(0, 2 * np.pi))
            c = c + _smooth_noise(rng, (T, 3), cfg.shake_m, cfg.shake_frames)
            target = _ema(pelvis, fps, cfg.look_lag_s)
            R, t = look_at(c, target)
            shake = _rotvec_to_rotmat(_smooth_noise(rng, (T, 3), np.deg2rad(cfg.shake_deg), cfg.shake_frames))
            R = shake @ R  # small rotation in the camera frame
            t = -np.einsum("tij,tj->ti", R, c)
            yield Scene(R, t, np.repeat(K[None], T, 0), size, "moving")

    return _first_in_view(candidates(), points, cfg.min_in_view)


# ---------------------------------------------------------------------------------------
# Camera regimes as users film (issue 27): tripod, gentle / strong hand-held, a walking
# operator, pan / follow from a fixed point, a slow drone-like orbit. ``static`` and
# ``moving`` above are the benchmark's historic scenes and stay exactly as they were.
# ---------------------------------------------------------------------------------------

#: Regimes PVA-Net is fine-tuned on (``bench.pva_data``) and the held-out one (never in training).
TRAIN_REGIMES = ("tripod", "handheld_gentle", "handheld_strong", "walking", "pan")
HELD_OUT_REGIMES = ("orbit",)
CAMERA_REGIMES = TRAIN_REGIMES + HELD_OUT_REGIMES


@dataclass
class HandheldConfig:
    """A phone held by a standing (``walk_m`` 0) or walking operator: shake drawn per scene.

    shake_deg / shake_m: U(range) std of the rotation (deg, per axis) and translation (m) shake;
    shake_hz: U(range) band centre of the shake (a Gaussian low-pass of σ = fps / (2π·hz) frames);
    bob_m / bob_hz: vertical walking bob; follow: the operator walks with the person (lagged path).
    """

    shake_deg: tuple[float, float] = (0.3, 0.8)
    shake_m: tuple[float, float] = (0.003, 0.01)
    shake_hz: tuple[float, float] = (2.0, 5.0)
    bob_m: tuple[float, float] = (0.0, 0.0)
    bob_hz: tuple[float, float] = (1.6, 2.0)
    orbit_deg_per_s: float = 5.0
    distance_m: tuple[float, float] = (2.5, 4.5)


#: The hand-held regimes (the issue: up to about 2° and 3 cm of shake at 1-5 Hz; a bob of ~1.5 cm at ~1.8 Hz).
HANDHELD = {
    "handheld_gentle": HandheldConfig(),
    "handheld_strong": HandheldConfig(shake_deg=(0.8, 2.0), shake_m=(0.01, 0.03), shake_hz=(1.0, 5.0)),
    "walking": HandheldConfig(
        shake_deg=(0.4, 1.5), shake_m=(0.005, 0.02), shake_hz=(1.0, 4.0), bob_m=(0.01, 0.02), orbit_deg_per_s=10.0
    ),
}


def handheld_camera(regime: str, pelvis: np.ndarray, points: np.ndarray, fps: float, rng: np.random.Generator) -> Scene:
    """A hand-held regime of :data:`HANDHELD`: :func:`moving_camera` with the shake drawn from its ranges."""
    h = HANDHELD[regime]
    hz = rng.uniform(*h.shake_hz)
    cfg = MovingCameraConfig(
        distance_m=h.distance_m,
        shake_deg=rng.uniform(*h.shake_deg),
        shake_m=rng.uniform(*h.shake_m),
        shake_frames=float(fps / (2 * np.pi * hz)),
        bob_m=rng.uniform(*h.bob_m),
        bob_hz=rng.uniform(*h.bob_hz),
        orbit_deg_per_s=h.orbit_deg_per_s,
    )
    scene = moving_camera(pelvis, points, fps, rng, cfg)
    scene.kind = regime
    return scene


def pan_camera(
    pelvis: np.ndarray,
    points: np.ndarray,
    fps: float,
    rng: np.random.Generator,
    distance_m=(3.0, 6.0),
    height_m=(1.2, 1.8),
    look_lag_s=(0.2, 0.6),
    shake_deg=0.1,
) -> Scene:
    """A camera on a fixed head panning / tilting to follow the person (lagged pelvis), slight operator shake."""
    T = pelvis.shape[0]
    K, size = phone_intrinsics(bool(rng.random() < 0.5))
    mean = pelvis.mean(0)

    def candidates():
        for k in range(20):
            d = rng.uniform(*distance_m) * (1.0 + 0.15 * k)
            az = rng.uniform(0, 2 * np.pi)
            c = mean + d * np.array([np.sin(az), 0.0, np.cos(az)])
            c[1] = rng.uniform(*height_m)
            target = _ema(pelvis, fps, rng.uniform(*look_lag_s))
            R, _ = look_at(np.repeat(c[None], T, 0), target)
            R = _rotvec_to_rotmat(_smooth_noise(rng, (T, 3), np.deg2rad(shake_deg), fps / (2 * np.pi * 2.0))) @ R
            yield Scene(R, -np.einsum("tij,j->ti", R, c), np.repeat(K[None], T, 0), size, "pan")

    return _first_in_view(candidates(), points, 0.9)


def orbit_camera(
    pelvis: np.ndarray,
    points: np.ndarray,
    fps: float,
    rng: np.random.Generator,
    distance_m=(4.0, 7.0),
    height_m=(2.5, 4.5),
    deg_per_s=(8.0, 20.0),
) -> Scene:
    """A slow drone-like orbit: constant angular rate about the lagged pelvis, high, looking down; smooth drift."""
    T = pelvis.shape[0]
    K, size = phone_intrinsics(False)

    def candidates():
        for k in range(20):
            d = rng.uniform(*distance_m) * (1.0 + 0.1 * k)
            rate = np.deg2rad(rng.uniform(*deg_per_s)) * rng.choice((-1.0, 1.0))
            az = rng.uniform(0, 2 * np.pi) + rate * np.arange(T) / fps
            follow = _ema(pelvis, fps, 1.0)
            c = follow + d * np.stack((np.sin(az), np.zeros(T), np.cos(az)), -1)
            c[:, 1] = rng.uniform(*height_m)
            c = c + _smooth_noise(rng, (T, 3), 0.02, fps * 0.5)  # wind drift, slow
            R, _ = look_at(c, _ema(pelvis, fps, 0.5))
            R = _rotvec_to_rotmat(_smooth_noise(rng, (T, 3), np.deg2rad(0.2), fps / (2 * np.pi * 1.0))) @ R  # gimbal
            yield Scene(R, -np.einsum("tij,tj->ti", R, c), np.repeat(K[None], T, 0), size, "orbit")

    return _first_in_view(candidates(), points, 0.9)


def make_scene(
    kind: str, pelvis: np.ndarray, points: np.ndarray, fps: float, rng: np.random.Generator, cfg=None
) -> Scene:
    """``kind`` = "static" (RICH-like), "moving" (EMDB-like) or a camera regime of :data:`CAMERA_REGIMES`."""
    if kind == "static":
        return static_camera(pelvis, points, rng, cfg or StaticCameraConfig())
    if kind == "moving":
        return moving_camera(pelvis, points, fps, rng, cfg or MovingCameraConfig())
    if kind == "tripod":
        scene = static_camera(pelvis, points, rng, cfg or StaticCameraConfig(portrait_prob=0.5))
        scene.kind = "tripod"
        return scene
    if kind in HANDHELD:
        return handheld_camera(kind, pelvis, points, fps, rng)
    if kind == "pan":
        return pan_camera(pelvis, points, fps, rng)
    if kind == "orbit":
        return orbit_camera(pelvis, points, fps, rng)
    raise ValueError(f"unknown scene kind {kind!r}; expected 'static', 'moving' or one of {', '.join(CAMERA_REGIMES)}")
