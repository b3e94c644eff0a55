"""Issue 27: camera features and stabilised dynamics of cues.features (fast)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from htd_refine.cues.features import (
    CAM_FEAT_DIM,
    camera_features,
    camera_induced_dynamics,
    init_features,
    stabilised_dynamics,
)

FPS = 30.0


def _cam_and_joints(T=60, shake=0.01, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(np.cumsum(rng.normal(0, shake, (T, 3)), 0)).as_matrix()
    t = np.cumsum(rng.normal(0, shake, (T, 3)), 0) + [0, 0, 4]
    jw = rng.normal(0, 0.3, (1, 17, 3)) + np.linspace(0, 1, T)[:, None, None] * np.array([1.0, 0, 0.5])
    jc = np.einsum("tij,tnj->tni", R, jw) + t[:, None]
    return R, t, jw, jc

def test_stabilised_plus_camera_share_is_the_camera_space_difference():
    R, t, jw, jc = _cam_and_joints()
    vs, as_ = stabilised_dynamics(jc, R, t, FPS)
    vi, ai = camera_induced_dynamics(jc, R, t, FPS)
    assert np.allclose(vs[1:] + vi[1:], np.diff(jc, axis=0) * FPS, atol=1e-9)
    assert np.allclose(as_[1:-1] + ai[1:-1], (jc[2:] - 2 * jc[1:-1] + jc[:-2]) * FPS ** 2, atol=1e-6)
    # the stabilised velocity is the world velocity in camera t's orientation: the shake is gone
    v_world = np.diff(jw, axis=0) * FPS
    assert np.allclose(vs[1:], np.einsum("tij,tnj->tni", R[1:], v_world), atol=1e-9)
    # only relative camera motion matters: a rigid change of the world frame changes nothing
    G = Rotation.from_rotvec([0.3, -1.0, 0.2]).as_matrix()
    R2 = np.einsum("tij,jk->tik", R, G.T)  # world' = G world
    assert np.allclose(stabilised_dynamics(jc, R2, t, FPS)[0][1:], vs[1:], atol=1e-9)

def test_camera_features_of_a_tripod_are_zero_and_the_base_is_unchanged():
    R, t, _, jc = _cam_and_joints(shake=0.0)
    f = camera_features(R, t, jc, FPS)
    assert f.shape == (len(R), CAM_FEAT_DIM) and np.abs(f).max() < 1e-6
    assert np.allclose(init_features(jc, FPS, R, t), init_features(jc, FPS), atol=1e-5)
    R, t, _, jc = _cam_and_joints(shake=0.02)
    f = camera_features(R, t, jc, FPS)
    assert np.abs(f[:, :3]).max() > 0.1  # rad/s of a shaking camera
