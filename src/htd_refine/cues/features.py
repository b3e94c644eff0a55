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


def init_features(joints_cam: np.ndarray, fps: float) -> np.ndarray:
    """(T,17,3) m camera-space joints → (T,17,13) float32 features (see module doc)."""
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
    from scipy.ndimage import gaussian_filter1d

    js = gaussian_filter1d(j, SMOOTH_S * float(fps), axis=0, mode="nearest") if len(j) > 1 else j
    vs = np.zeros_like(j)
    acs = np.zeros_like(j)
    if len(j) > 2:
        vs[1:] = (js[1:] - js[:-1]) * float(fps)
        vs[0] = vs[1]
        acs[1:-1] = (js[2:] - 2 * js[1:-1] + js[:-2]) * float(fps) ** 2
        acs[0], acs[-1] = acs[1], acs[-2]
    out = np.concatenate((rel, v * VEL_SCALE, logz, vs * VEL_SCALE, acs * ACC_SCALE), -1)
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


__all__ = ["init_features", "INIT_FEAT_DIM", "VEL_SCALE", "ACC_SCALE", "SMOOTH_S", "VEL_BASE", "ACC_BASE"]
