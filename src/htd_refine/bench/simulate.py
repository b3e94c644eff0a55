"""Simulated HMR initialisations: error models of the paper's three baselines.

Each model corrupts the GT the way its method errs, then returns a world-space
:class:`~htd_refine.sequence.MotionSequence` carrying the camera *the method believes in*
(its estimated camera), as a real reader would deliver it. Models and their calibration are
described in ``docs/benchmark_models.md``; ``scripts/calibrate_sims.py`` measures them.

* **TRAM-like** (:func:`tram_like`): per-frame camera-space pose and root-depth noise (white →
  jitter) plus slow biases (→ MPJPE), mapped to the world with a SLAM-like camera whose metric
  scale is off by ×U(0.85, 1.15) and whose rotation drifts slowly. ``traj_filter=True`` applies
  TRAM's Gaussian trajectory filter (σ = 3 frames) on the root translation.
* **GVHMR-like** (:class:`GvhmrLikeErrors`): predicts world motion directly: temporally
  low-passed pose (over-smoothed dynamics), a lagged low-passed root path, heading drift (yaw
  random walk) and a per-clip speed error; camera = the TRAM-like camera (the paper evaluates
  GVHMR with TRAM's cameras).
* **Human3R-like** (:func:`human3r_like`): the TRAM structure with much larger white noise and
  a noisier per-frame camera.

**Camera sources** (:func:`apply_camera_source`, ``bench --camera-source``): which camera the init
carries and so in which world its motion is expressed. Every model produces an in-camera root
(``meta['incam']``, as the readers deliver it) and a native world motion:

* ``roots``: the native world motion with the camera recovered in closed form from its world and
  in-camera roots, as GVHMR and WHAM users do (``meta['camera'] = "from roots"``). For the
  camera-space models this is their own SLAM-like camera (×U(0.85, 1.15) scale, drift, noise).
* ``exact``: the scene's true camera, hand shake included; the world motion is the in-camera
  estimate mapped through it (``meta['camera'] = "given"``).
* ``slam``: a SLAM trajectory of the true camera: its shake, plus a slow rotation and centre
  drift, and a metric scale error ×U(0.7, 1.3) of the whole layout (camera path and the human
  placed in it, about the first camera; :class:`SlamCameraErrors`) — the case scale calibration
  exists for. ``meta['camera_scale']`` is the factor applied.

Camera-space → world follows the paper (Sec. 3.1): ``Γ_w = R_c Γ_c``,
``τ_w = t_c + R_c(τ_c + J0) − J0`` with ``J0`` the body's rest pelvis and
``{R_c, t_c}`` camera-to-world (``R_c = R_w2c^T``, ``t_c = −R_w2c^T t_w2c``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Union

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..conventions import FAMILY_REST_PELVIS
from ..core.geometry import extrinsics_from_roots, incam_to_world, invert_rigid, world_to_incam
from ..optim.camera import FROM_ROOTS
from ..sequence import MotionSequence
from .filters import gaussian_traj_filter, smooth_rotvecs
from .scenes import Scene, _ema

# ---------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------


def colored_noise(rng: np.random.Generator, shape, std: float, frames: float) -> np.ndarray:
    """Gaussian noise of marginal std ``std``; ``frames`` > 0 low-passes it (Gaussian σ, frames) first."""
    n = rng.standard_normal(shape)
    if frames > 0:
        # scipy's kernel (radius int(4σ + 0.5)); dividing by its L2 norm restores unit variance.
        r = int(4.0 * frames + 0.5)
        k = np.exp(-0.5 * (np.arange(-r, r + 1) / frames) ** 2)
        k /= k.sum()
        n = gaussian_filter1d(n, frames, axis=0, mode="wrap") / np.sqrt((k**2).sum())
    return n * std


def _R(rv: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(*rv.shape[:-1], 3, 3)


def _rv(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(*R.shape[:-2], 3)


def perturb(rv: np.ndarray, noise_rv: np.ndarray) -> np.ndarray:
    """Left-compose a small rotation: ``exp(noise) · R(rv)`` (axis-angle in and out)."""
    return _rv(_R(noise_rv) @ _R(rv))


def to_camera_params(go_w, tr_w, R_w2c, t_w2c, J0):
    """World (Γ_w, τ_w) → camera (Γ_c, τ_c) with world-to-camera extrinsics."""
    return world_to_incam(go_w, tr_w, R_w2c, t_w2c, J0)


def to_world_params(go_c, tr_c, R_w2c, t_w2c, J0):
    """Paper eq. (1)-(2): ``Γ_w = R_c Γ_c``, ``τ_w = t_c + R_c(τ_c + J0) − J0`` (R_c, t_c = inverse of
    world-to-camera)."""
    return incam_to_world(go_c, tr_c, *invert_rigid(R_w2c, t_w2c), J0)


# ---------------------------------------------------------------------------------------
# error models
# ---------------------------------------------------------------------------------------


@dataclass
class CameraEstimateErrors:
    """Errors of an estimated (SLAM-like) camera trajectory.

    scale_range: the camera path (centres relative to frame 0) is scaled by U(scale_range) —
        the metric-scale error of monocular SLAM.
    rot_drift_deg / rot_drift_frames: slowly varying world-frame rotation error (deg std,
        Gaussian correlation σ in frames).
    rot_white_deg, trans_white_m: per-frame rotation (deg) and centre (m) noise.
    """

    scale_range: tuple[float, float] = (0.85, 1.15)
    rot_drift_deg: float = 1.0
    rot_drift_frames: float = 60.0
    rot_white_deg: float = 0.05
    trans_white_m: float = 0.002


@dataclass
class CameraSpaceErrors:
    """Camera-space HMR errors (TRAM / Human3R structure).

    pose_white_deg: per-axis noise on every local joint rotation (deg), correlated over
        ``pose_white_frames`` (Gaussian σ in frames; 0 = white) → jitter, MPJAE.
    pose_bias_deg: slowly varying pose error (deg), correlated over ``bias_frames`` → MPJPE.
    orient_white_deg / orient_bias_deg: the same on the camera-space root orientation.
    depth_white_m: root depth noise along the viewing ray (m; the 2D projection is kept).
    depth_bias_rel: slowly varying relative depth error (fraction of depth).
    lateral_white_m: root noise parallel to the image plane (m).
    white_frames: correlation (Gaussian σ, frames) of the root depth/lateral "white" noise.
    camera: errors of the method's camera estimate.
    traj_filter / traj_filter_sigma: TRAM's Gaussian root filter (frames) on the world translation.
    """

    pose_white_deg: float = 2.0
    pose_bias_deg: float = 5.0
    orient_white_deg: float = 1.5
    orient_bias_deg: float = 3.0
    depth_white_m: float = 0.02
    depth_bias_rel: float = 0.05
    lateral_white_m: float = 0.003
    white_frames: float = 0.7
    pose_white_frames: float = 2.0
    bias_frames: float = 15.0
    camera: CameraEstimateErrors = field(default_factory=CameraEstimateErrors)
    traj_filter: bool = False
    traj_filter_sigma: float = 3.0
    name: str = "camera_space"


@dataclass
class GvhmrLikeErrors:
    """World-space GVHMR-like errors: smooth, over-smoothed and drifting.

    pose_lowpass_frames: Gaussian σ (frames) low-pass on local joint rotations (over-smoothing).
    pose_bias_deg / bias_frames: slow pose error (deg, correlation frames).
    pose_white_deg: small per-frame pose noise (deg).
    orient_lowpass_frames: low-pass on the world root orientation (frames).
    traj_lowpass_frames: low-pass of the root velocity (frames).
    lag_s: causal lag (exponential time constant, s) of the root path and orientation.
    heading_rate_deg_s: std of the heading-drift rate (deg/s), correlated over 2 s; the heading
        error is its integral (yaw about world y, applied to velocity and orientation).
    speed_scale_std: per-clip relative speed error (the path is integrated from scaled velocity).
    root_bias_m: slow root position error (m, over ``bias_frames``).
    camera: the SLAM-like camera estimate, used only with ``camera_from_roots=False``.
    camera_from_roots: GVHMR saves no camera; its users recover one in closed form from the
        world and in-camera roots (``extrinsics_from_roots``), so world motion, camera and image
        agree by construction. True (default) simulates that: the in-camera root is the true
        camera-space root, over-smoothed like the rest (``orient_lowpass_frames``,
        ``traj_lowpass_frames``) with a slow relative depth error ``incam_depth_rel``.
        False pairs the drifting world motion with an independent SLAM-like camera, which
        disagrees with it (an inconsistent input that no refinement in camera space can fix).
    incam_depth_rel: slow relative depth error of the in-camera root (fraction, over ``bias_frames``).
    """

    pose_lowpass_frames: float = 2.0
    pose_bias_deg: float = 6.0
    bias_frames: float = 20.0
    pose_white_deg: float = 0.3
    orient_lowpass_frames: float = 2.0
    traj_lowpass_frames: float = 3.0
    lag_s: float = 0.05
    heading_rate_deg_s: float = 4.0
    speed_scale_std: float = 0.08
    root_bias_m: float = 0.03
    camera: CameraEstimateErrors = field(default_factory=CameraEstimateErrors)
    camera_from_roots: bool = True
    incam_depth_rel: float = 0.03
    name: str = "gvhmr_like"


def tram_like(traj_filter: bool = False, **kw) -> CameraSpaceErrors:
    """TRAM-like preset (calibrated on EMDB Table 1 / 4 rows; see docs/benchmark_models.md)."""
    p = dict(
        pose_white_deg=1.5,
        pose_bias_deg=3.3,
        orient_white_deg=0.7,
        orient_bias_deg=2.0,
        depth_white_m=0.035,
        depth_bias_rel=0.02,
        lateral_white_m=0.002,
        white_frames=1.0,
        pose_white_frames=2.5,
        bias_frames=15.0,
        camera=CameraEstimateErrors(
            scale_range=(0.85, 1.15), rot_drift_deg=2.0, rot_white_deg=0.02, trans_white_m=0.001
        ),
        traj_filter=traj_filter,
        name="tram_like" + ("+filter" if traj_filter else ""),
    )
    p.update(kw)
    return CameraSpaceErrors(**p)


def gvhmr_like(**kw) -> GvhmrLikeErrors:
    """GVHMR-like preset (calibrated on EMDB Table 1 / RICH Table 2 rows)."""
    p = dict(
        pose_white_deg=0.1,
        pose_bias_deg=4.0,
        heading_rate_deg_s=8.0,
        speed_scale_std=0.1,
        camera=CameraEstimateErrors(
            scale_range=(0.85, 1.15), rot_drift_deg=2.0, rot_white_deg=0.02, trans_white_m=0.001
        ),
    )
    p.update(kw)
    return GvhmrLikeErrors(**p)


def human3r_like(**kw) -> CameraSpaceErrors:
    """Human3R-like preset: large per-frame noise everywhere, noisy per-frame camera."""
    p = dict(
        pose_white_deg=3.5,
        pose_bias_deg=6.0,
        orient_white_deg=2.0,
        orient_bias_deg=3.0,
        depth_white_m=0.08,
        depth_bias_rel=0.05,
        lateral_white_m=0.008,
        white_frames=0.7,
        pose_white_frames=1.0,
        bias_frames=15.0,
        camera=CameraEstimateErrors(scale_range=(0.8, 1.2), rot_drift_deg=2.0, rot_white_deg=0.2, trans_white_m=0.004),
        name="human3r_like",
    )
    p.update(kw)
    return CameraSpaceErrors(**p)


MODELS = {
    "tram": tram_like,
    "tram_filter": lambda **kw: tram_like(True, **kw),
    "gvhmr": gvhmr_like,
    "human3r": human3r_like,
}

ErrorModel = Union[CameraSpaceErrors, GvhmrLikeErrors]

# ---------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------


def estimate_camera(
    scene: Scene, rng: np.random.Generator, err: CameraEstimateErrors, fps: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """A corrupted copy (R_w2c, t_w2c) of the scene's camera and the scale factor used."""
    T = scene.R_w2c.shape[0]
    R_c = np.transpose(scene.R_w2c, (0, 2, 1))
    c = scene.centers
    s = float(rng.uniform(*err.scale_range))
    c_est = c[:1] + s * (c - c[:1]) + colored_noise(rng, (T, 3), err.trans_white_m, 0)
    drift = colored_noise(rng, (T, 3), np.deg2rad(err.rot_drift_deg), err.rot_drift_frames)
    drift = drift - drift[:1]  # frame 0 is the reference of a SLAM world
    white = colored_noise(rng, (T, 3), np.deg2rad(err.rot_white_deg), 0)
    R_c_est = _R(drift) @ _R(white) @ R_c
    R_w2c = np.transpose(R_c_est, (0, 2, 1))
    return R_w2c, -np.einsum("tij,tj->ti", R_w2c, c_est), s


def _rest_pelvis(family: str, body=None) -> np.ndarray:
    if body is not None:
        return body.rest_pelvis().detach().cpu().double().numpy()
    return np.asarray(FAMILY_REST_PELVIS[family], np.float64)


def simulate(gt, scene: Scene, model: ErrorModel, rng: np.random.Generator, body=None) -> MotionSequence:
    """Simulate one method's output for GT ``gt`` (:class:`~htd_refine.bench.retarget.GroundTruth`) seen by
    ``scene``."""
    if isinstance(model, GvhmrLikeErrors):
        return _simulate_gvhmr(gt, scene, model, rng, body)
    if isinstance(model, CameraSpaceErrors):
        return _simulate_camera_space(gt, scene, model, rng, body)
    raise TypeError(f"unknown error model {type(model).__name__}")


def _pack(gt, scene, go_w, pose, tr_w, R_est, t_est, model, extra) -> MotionSequence:
    f32 = np.float32
    return MotionSequence(
        global_orient=go_w.astype(f32),
        body_pose=pose.astype(f32),
        transl=tr_w.astype(f32),
        R_w2c=R_est.astype(f32),
        t_w2c=t_est.astype(f32),
        K=scene.K.astype(f32),
        fps=gt.fps,
        family=gt.family,
        betas=gt.betas,
        image_size=tuple(scene.image_size),
        meta={
            "source": f"simulated:{model.name}:{gt.name}",
            "kind": "simulated",
            "model": model.name,
            "model_params": _jsonable(asdict(model)),
            **extra,
        },
    )


def _jsonable(d):
    return {
        k: (_jsonable(v) if isinstance(v, dict) else (list(v) if isinstance(v, tuple) else v)) for k, v in d.items()
    }


def _simulate_camera_space(gt, scene, m: CameraSpaceErrors, rng, body) -> MotionSequence:
    T = gt.num_frames
    J0 = _rest_pelvis(gt.family, body)
    d2r = np.deg2rad
    go_c, tr_c = to_camera_params(gt.global_orient, gt.transl, scene.R_w2c, scene.t_w2c, J0)
    nb = gt.body_pose.shape[1] // 3
    pose_noise = colored_noise(rng, (T, nb, 3), d2r(m.pose_white_deg), m.pose_white_frames) + colored_noise(
        rng, (T, nb, 3), d2r(m.pose_bias_deg), m.bias_frames
    )
    pose = perturb(gt.body_pose.reshape(T, nb, 3), pose_noise).reshape(T, -1)
    go_noise = colored_noise(rng, (T, 3), d2r(m.orient_white_deg), m.pose_white_frames) + colored_noise(
        rng, (T, 3), d2r(m.orient_bias_deg), m.bias_frames
    )
    go_c = perturb(go_c, go_noise)
    pel_c = tr_c + J0
    z = pel_c[:, 2:3]
    z_new = z * (1 + colored_noise(rng, (T, 1), m.depth_bias_rel, m.bias_frames)) + colored_noise(
        rng, (T, 1), m.depth_white_m, m.white_frames
    )
    pel_c = pel_c * (z_new / z)  # along the viewing ray: the 2D position is kept
    pel_c[:, :2] += colored_noise(rng, (T, 2), m.lateral_white_m, m.white_frames)
    R_est, t_est, s = estimate_camera(scene, rng, m.camera, gt.fps)
    go_w, tr_w = to_world_params(go_c, pel_c - J0, R_est, t_est, J0)
    seq = _pack(
        gt,
        scene,
        go_w,
        pose,
        tr_w,
        R_est,
        t_est,
        m,
        {"camera_scale": s, "incam": {"global_orient": go_c, "transl": pel_c - J0}},
    )
    if m.traj_filter:
        seq = gaussian_traj_filter(seq, m.traj_filter_sigma)
    return seq


def _yaw(angle: np.ndarray) -> np.ndarray:
    return _R(np.stack((np.zeros_like(angle), angle, np.zeros_like(angle)), -1))


def _simulate_gvhmr(gt, scene, m: GvhmrLikeErrors, rng, body) -> MotionSequence:
    T, fps = gt.num_frames, gt.fps
    J0 = _rest_pelvis(gt.family, body)
    d2r = np.deg2rad
    nb = gt.body_pose.shape[1] // 3
    lp = lambda s: lambda x: gaussian_filter1d(x, s, axis=0, mode="nearest") if s > 0 else x  # noqa: E731
    pose = smooth_rotvecs(gt.body_pose.reshape(T, nb, 3), lp(m.pose_lowpass_frames))
    pose_noise = colored_noise(rng, (T, nb, 3), d2r(m.pose_bias_deg), m.bias_frames) + colored_noise(
        rng, (T, nb, 3), d2r(m.pose_white_deg), 0
    )
    pose = perturb(pose, pose_noise).reshape(T, -1)
    # Heading drift: integral of a smooth random rate, zero at frame 0.
    rate = colored_noise(rng, (T,), d2r(m.heading_rate_deg_s), 2.0 * fps)
    yaw = np.cumsum(rate) / fps
    yaw -= yaw[0]
    Ry = _yaw(yaw)
    pel = gt.transl + J0
    vel = np.diff(pel, axis=0)
    vel = lp(m.traj_lowpass_frames)(vel) * (1.0 + m.speed_scale_std * rng.standard_normal())
    vel = np.einsum("tij,tj->ti", Ry[1:], vel)
    pel_new = np.concatenate((pel[:1], pel[:1] + np.cumsum(vel, axis=0)), 0)
    pel_new = _ema(pel_new, fps, m.lag_s) + colored_noise(rng, (T, 3), m.root_bias_m, m.bias_frames)
    go = smooth_rotvecs(gt.global_orient[:, None], lambda q: _ema(lp(m.orient_lowpass_frames)(q), fps, m.lag_s))[:, 0]
    go = _rv(Ry @ _R(go))
    if not m.camera_from_roots:
        R_est, t_est, s = estimate_camera(scene, rng, m.camera, fps)
        return _pack(gt, scene, go, pose, pel_new - J0, R_est, t_est, m, {"camera_scale": s})
    go_c, tr_c = to_camera_params(gt.global_orient, gt.transl, scene.R_w2c, scene.t_w2c, J0)
    go_c = smooth_rotvecs(go_c[:, None], lambda q: _ema(lp(m.orient_lowpass_frames)(q), fps, m.lag_s))[:, 0]
    pel_c = _ema(lp(m.traj_lowpass_frames)(tr_c + J0), fps, m.lag_s)
    pel_c = pel_c * (1 + colored_noise(rng, (T, 1), m.incam_depth_rel, m.bias_frames))  # along the viewing ray
    R_est, t_est = extrinsics_from_roots(go, pel_new - J0, go_c, pel_c - J0, J0)
    return _pack(
        gt,
        scene,
        go,
        pose,
        pel_new - J0,
        R_est,
        t_est,
        m,
        {"camera_scale": 1.0, "camera": FROM_ROOTS, "incam": {"global_orient": go_c, "transl": pel_c - J0}},
    )


# ---------------------------------------------------------------------------------------
# camera sources
# ---------------------------------------------------------------------------------------

CAMERA_SOURCES = ("roots", "exact", "slam")


@dataclass
class SlamCameraErrors:
    """A SLAM trajectory of the true (shaking) camera: slow drift and a metric scale error.

    scale_range: the whole layout (camera centres and the human placed through them) is scaled
        about the first camera by U(scale_range), as a monocular SLAM world whose metric scale is off.
    rot_drift_deg / drift_frames: slowly varying rotation error (deg std, Gaussian correlation
        σ in frames), zero at frame 0 (the SLAM world's reference).
    centre_drift_m: slowly varying camera-centre error (m std, same correlation), zero at frame 0.
    """

    scale_range: tuple[float, float] = (0.7, 1.3)
    rot_drift_deg: float = 1.0
    centre_drift_m: float = 0.03
    drift_frames: float = 90.0


def slam_camera(
    scene: Scene, rng: np.random.Generator, err: SlamCameraErrors = SlamCameraErrors()
) -> tuple[np.ndarray, np.ndarray, float]:
    """(R_w2c, t_w2c) of the drifted true camera (before the scale) and the scale factor drawn."""
    T = scene.R_w2c.shape[0]
    s = float(rng.uniform(*err.scale_range))
    drift = colored_noise(rng, (T, 3), np.deg2rad(err.rot_drift_deg), err.drift_frames)
    drift -= drift[:1]
    dc = colored_noise(rng, (T, 3), err.centre_drift_m, err.drift_frames)
    dc -= dc[:1]
    R_c = _R(drift) @ np.transpose(scene.R_w2c, (0, 2, 1))
    R_w2c = np.transpose(R_c, (0, 2, 1))
    return R_w2c, -np.einsum("tij,tj->ti", R_w2c, scene.centers + dc), s


def apply_camera_source(
    seq: MotionSequence,
    scene: Scene,
    source: str,
    rng: np.random.Generator,
    J0,
    slam: SlamCameraErrors = SlamCameraErrors(),
    scale: "float | None" = None,
) -> MotionSequence:
    """The init as the chosen camera source delivers it (see the module docstring).

    ``rng`` draws the SLAM errors (use one stream per clip and scene, shared by every init);
    ``scale`` overrides the drawn SLAM scale (tests).
    """
    from ..optim.camera import GIVEN
    from ..optim.scale import apply_scale

    if source == "roots":
        return seq.replace(meta={**seq.meta, "camera": FROM_ROOTS, "camera_source": "roots"})
    if source not in CAMERA_SOURCES:
        raise ValueError(f"unknown camera source {source!r}; expected one of {CAMERA_SOURCES}")
    inc = seq.meta.get("incam")
    if inc is None:
        raise ValueError(f"{seq.meta.get('source')}: camera source {source!r} needs the in-camera root (meta['incam'])")
    J0 = np.asarray(J0, np.float64)
    if source == "exact":
        R, t, s = np.asarray(scene.R_w2c, np.float64), np.asarray(scene.t_w2c, np.float64), 1.0
    else:
        R, t, s = slam_camera(scene, rng, slam)
        s = float(scale) if scale is not None else s
    go_w, tr_w = to_world_params(
        np.asarray(inc["global_orient"], np.float64), np.asarray(inc["transl"], np.float64), R, t, J0
    )
    f32 = np.float32
    out = seq.replace(
        global_orient=go_w.astype(f32),
        transl=tr_w.astype(f32),
        R_w2c=R.astype(f32),
        t_w2c=t.astype(f32),
        meta={**seq.meta, "camera": GIVEN, "camera_source": source, "camera_scale": s},
    )
    if source == "slam":
        out = apply_scale(out, J0, s, "layout")
    return out
