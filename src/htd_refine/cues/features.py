"""Input features of PVA-Net's optional second stream: the HMR initialization's own joints.

``init_features(joints_cam, fps)`` turns the initialization's camera-space COCO-17 joints
(T,17,3) m (OpenCV camera of each frame: ``R_w2c · J_w + t_w2c``) into per-joint features
(T,17,:data:`INIT_FEAT_DIM`):

* ``[0:3]`` joint minus the hip centre, m (the pose, depth-free);
* ``[3:6]`` backward-difference velocity ``(J_t − J_{t−1})·fps`` × :data:`VEL_SCALE` (s/m),
  frame 0 copies frame 1 (the network denoises the initialization's dynamics from these);
* ``[6]``   log of the joint depth (m), clipped at 0.1 m;
* ``[7:10]`` velocity of the joints smoothed over time (Gaussian σ = :data:`SMOOTH_S` s),
  backward difference × fps × :data:`VEL_SCALE`;
* ``[10:13]`` acceleration of the smoothed joints (central second difference × fps²) ×
  :data:`ACC_SCALE` (s²/m).

``[7:10]`` and ``[10:13]`` are the *base* a model with ``dyn_base="init"`` adds its velocity /
acceleration heads to (the network predicts a correction of the initialization's own
dynamics, :data:`VEL_BASE` / :data:`ACC_BASE` slices).

**The camera stream** (issue 27; a model with ``config.cam_feat_dim > 0``):
:func:`camera_features` turns the camera the optimiser refines with (``R_w2c (T,3,3)``,
``t_w2c (T,3)`` m, world-to-camera, OpenCV axes) and the initialization's camera-space joints
into per-frame features (T, :data:`CAM_FEAT_DIM`): the camera's angular velocity in its own
frame (rad/s, from ``R_t R_{t−1}^T``), the velocity of its centre in its frame (m/s) ×
:data:`VEL_SCALE`, and the part of every joint's camera-space velocity / acceleration that the
camera's own motion makes (:func:`camera_induced_dynamics`) × :data:`VEL_SCALE` /
:data:`ACC_SCALE`.

**Stabilised dynamics** (``config.dyn_frame = "stabilised"``): the network predicts
``V_s^t = R_t (J_w^t − J_w^{t−1})·fps`` and ``A_s^t = R_t (J_w^{t+1} − 2J_w^t + J_w^{t−1})·fps²``
— the world motion seen in the orientation of camera ``t``, with the camera's shake and pan
removed — and inference adds back the camera-induced part computed from the given camera and
the initialization's joints (:func:`camera_induced_dynamics`), so the cue is again the
camera-space ``V_c``, ``A_c`` that E_V and E_A compare with. With a tripod both are the same.
Only the camera's *relative* motion enters, so the world frame of the camera does not matter.

The features are computed on the whole sequence and then cut into windows, in training and
at inference alike, so a window's first frame sees the true backward difference.
``fps`` is the rate the network runs at (its training rate; inference resamples first).
"""
from __future__ import annotations

import numpy as np

INIT_FEAT_DIM = 13
#: Velocity features are multiplied by this (s/m): body-part speeds of a few m/s → O(1).
VEL_SCALE = 0.5
#: Acceleration features are multiplied by this (s²/m): tens of m/s² → O(1).
ACC_SCALE = 0.05
#: Temporal smoothing (Gaussian σ, seconds) of the joints behind the base dynamics.
SMOOTH_S = 0.05
VEL_BASE = slice(7, 10)
ACC_BASE = slice(10, 13)


#: Per-frame camera features: angular velocity (3), centre velocity (3), induced joint velocity (51) and acceleration
# (51).
CAM_FEAT_DIM = 6 + 17 * 3 * 2


def _world_joints(joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray) -> np.ndarray:
    """Camera-space joints (T,J,3) → world (T,J,3): ``R^T (J_c − t)``."""
    return np.einsum("tji,tnj->tni", R_w2c, joints_cam - t_w2c[:, None])


def stabilised_dynamics(joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float):
    """Stabilised velocity (T,J,3) m/s and acceleration (T,J,3) m/s² (module doc); frame 0 (vel), 0 and T−1 (acc)
    NaN."""
    jc = np.asarray(joints_cam, np.float64)
    R, t = np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64)
    jw = _world_joints(jc, R, t)
    v = np.full_like(jw, np.nan)
    a = np.full_like(jw, np.nan)
    if len(jw) > 1:
        v[1:] = np.einsum("tij,tnj->tni", R[1:], jw[1:] - jw[:-1]) * fps
    if len(jw) > 2:
        a[1:-1] = np.einsum("tij,tnj->tni", R[1:-1], jw[2:] - 2 * jw[1:-1] + jw[:-2]) * fps**2
    return v, a


def camera_induced_dynamics(joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float):
    """The camera's share of the camera-space velocity / acceleration of ``joints_cam`` (T,J,3) m:
    ``V_c − V_s`` (m/s) and ``A_c − A_s`` (m/s²), (T,J,3) each, 0 where undefined (frame 0; 0 and T−1)."""
    jc = np.asarray(joints_cam, np.float64)
    vs, as_ = stabilised_dynamics(jc, R_w2c, t_w2c, fps)
    vc = np.full_like(jc, np.nan)
    ac = np.full_like(jc, np.nan)
    if len(jc) > 1:
        vc[1:] = (jc[1:] - jc[:-1]) * fps
    if len(jc) > 2:
        ac[1:-1] = (jc[2:] - 2 * jc[1:-1] + jc[:-2]) * fps**2
    return np.nan_to_num(vc - vs), np.nan_to_num(ac - as_)


def camera_features(R_w2c: np.ndarray, t_w2c: np.ndarray, joints_cam: np.ndarray, fps: float) -> np.ndarray:
    """(T, :data:`CAM_FEAT_DIM`) float32 camera-motion features (module doc); frame 0 copies frame 1."""
    from scipy.spatial.transform import Rotation

    R, t = np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64)
    T = len(R)
    if R.shape != (T, 3, 3) or t.shape != (T, 3):
        raise ValueError(f"camera must be R_w2c (T,3,3) and t_w2c (T,3), got {R.shape} and {t.shape}")
    w = np.zeros((T, 3))
    u = np.zeros((T, 3))
    if T > 1:
        dR = np.einsum("tij,tkj->tik", R[1:], R[:-1])  # R_t R_{t-1}^T
        w[1:] = Rotation.from_matrix(dR).as_rotvec() * fps
        u[1:] = (t[1:] - np.einsum("tij,tj->ti", dR, t[:-1])) * fps  # −R_t (C_t − C_{t−1})·fps
        w[0], u[0] = w[1], u[1]
    vi, ai = camera_induced_dynamics(joints_cam, R, t, fps)
    if T > 1:
        vi[0] = vi[1]
    if T > 2:
        ai[0], ai[-1] = ai[1], ai[-2]
    out = np.concatenate((w, u * VEL_SCALE, (vi * VEL_SCALE).reshape(T, -1), (ai * ACC_SCALE).reshape(T, -1)), -1)
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


def init_features(joints_cam: np.ndarray, fps: float, R_w2c=None, t_w2c=None) -> np.ndarray:
    """(T,17,3) m camera-space joints → (T,17,13) float32 features (see module doc).

    With a camera (``R_w2c``, ``t_w2c``) the base dynamics ``[7:13]`` are the *stabilised* ones
    (the smoothed world joints differentiated and turned into camera ``t``'s orientation), the
    base of a ``dyn_frame="stabilised"`` model; without, camera-space (the shipped model's)."""
    j = np.asarray(joints_cam, np.float64)
    if j.ndim != 3 or j.shape[1:] != (17, 3):
        raise ValueError(f"init joints must be (T,17,3), got {j.shape}")
    hip = 0.5 * (j[:, 11] + j[:, 12])
    rel = j - hip[:, None]
    v = np.zeros_like(j)
    if len(j) > 1:
        v[1:] = (j[1:] - j[:-1]) * float(fps)
        v[0] = v[1]
    logz = np.log(np.clip(j[..., 2:3], 0.1, None))
    from ..core.gauss import gaussian_filter1d_nearest as gauss  # scipy.ndimage's, bit for bit, without its import

    stab = R_w2c is not None
    if stab:
        R, t = np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64)
        jw = _world_joints(j, R, t)
        js = gauss(jw, SMOOTH_S * float(fps), axis=0) if len(j) > 1 else jw
    else:
        js = gauss(j, SMOOTH_S * float(fps), axis=0) if len(j) > 1 else j
    vs = np.zeros_like(j)
    acs = np.zeros_like(j)
    if len(j) > 2:
        vs[1:] = (js[1:] - js[:-1]) * float(fps)
        vs[0] = vs[1]
        acs[1:-1] = (js[2:] - 2 * js[1:-1] + js[:-2]) * float(fps) ** 2
        acs[0], acs[-1] = acs[1], acs[-2]
        if stab:  # into each frame's camera orientation
            vs = np.einsum("tij,tnj->tni", R, vs)
            acs = np.einsum("tij,tnj->tni", R, acs)
    out = np.concatenate((rel, v * VEL_SCALE, logz, vs * VEL_SCALE, acs * ACC_SCALE), -1)
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


__all__ = [
    "init_features",
    "camera_features",
    "camera_induced_dynamics",
    "stabilised_dynamics",
    "CAM_FEAT_DIM",
    "INIT_FEAT_DIM",
    "VEL_SCALE",
    "ACC_SCALE",
    "SMOOTH_S",
    "VEL_BASE",
    "ACC_BASE",
]
