"""Issue 27: the keypoint-consistency gate on PVA-Net's velocity cues (cues.gate; fast, synthetic)."""
from __future__ import annotations

import numpy as np

from htd_refine.cues.cues import Cues
from htd_refine.cues.gate import apply_gate, image_velocity, keypoint_gate

FPS = 30.0
K = np.array([[1000.0, 0, 960], [0, 1000, 540], [0, 0, 1]])


def _scene(T=90, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    X = rng.normal(0, 0.3, (1, 17, 3)) + np.stack((0.5 * np.sin(2 * t), 0.1 * np.cos(3 * t), 4 + 0.3 * t), -1)[:, None]
    kp = np.einsum("ij,tnj->tni", K, X)
    kp = kp[..., :2] / kp[..., 2:]
    V = np.zeros_like(X)
    V[1:] = np.diff(X, axis=0) * FPS
    return X, kp, V, rng


def test_image_velocity_is_the_projection_derivative():
    X, kp, V, _ = _scene()
    u = image_velocity(X[1:], V[1:], K)
    assert np.allclose(u, np.diff(kp, axis=0) * FPS, rtol=0.05, atol=2.0)


def test_gate_trusts_good_cues_and_lowers_wrong_ones():
    X, kp, V, rng = _scene()
    noisy_init = X + rng.normal(0, 0.01, X.shape)  # a jittery init: good cues explain the image better
    g, info = keypoint_gate(kp, None, K, noisy_init, V, FPS)
    assert g == 1.0 and info["res_cue_px_s"] < info["res_init_px_s"]
    wrong = V + np.cumsum(rng.normal(0, 0.3, V.shape), 0) * 0.2  # cues that drift away from the motion
    g2, info2 = keypoint_gate(kp, None, K, X, wrong, FPS)
    assert 0.05 <= g2 < 0.5 and info2["res_cue_px_s"] > info2["res_init_px_s"]
    c = Cues(vel=V.astype(np.float32), acc=np.zeros_like(V, np.float32), fps=FPS)
    same = apply_gate(c, 1.0, info)
    assert same.vel_conf is None and same.meta["gate"] is info  # trusted: the arrays come back as they were
    low = apply_gate(c, g2, info2)
    assert np.allclose(low.vel_conf[1:], g2) and np.allclose(low.acc_conf[1:-1], g2)


def test_camera_share_gate_is_one_on_a_tripod_and_small_under_strong_shake():
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.gate import camera_share_gate

    X, _, _, rng = _scene()
    T = len(X)
    R0, t0 = np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3))
    assert camera_share_gate(X, R0, t0, FPS)[0] == 1.0
    from scipy.ndimage import gaussian_filter1d

    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    R = Rotation.from_rotvec(np.deg2rad(2.0) * shake / shake.std()).as_matrix()
    g, info = camera_share_gate(X, R, t0, FPS)
    assert g < 0.2 and info["camera_acc_rms"] > 20.0
    gentle = Rotation.from_rotvec(np.deg2rad(0.1) * shake / shake.std()).as_matrix()
    assert camera_share_gate(X, gentle, t0, FPS)[0] > g


def test_camera_share_gate_discounts_the_share_the_cue_already_carries():
    """Round 3: a cue that carries the camera's own acceleration keeps its weight; one that carries none gets round
    2's weight; half of it, in between (and never below round 2's)."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.features import camera_induced_dynamics
    from htd_refine.cues.gate import camera_share_gate, carried_share

    X, _, _, rng = _scene()
    T = len(X)
    t0 = np.zeros((T, 3))
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    R = Rotation.from_rotvec(np.deg2rad(1.0) * shake / shake.std()).as_matrix()
    _, a_cam = camera_induced_dynamics(X, R, t0, FPS)
    body = rng.normal(0, 5.0, X.shape)  # the person's own acceleration: uncorrelated with the shake
    body[0] = body[-1] = 0.0
    g_none, _ = camera_share_gate(X, R, t0, FPS)
    g_blind, i_blind = camera_share_gate(X, R, t0, FPS, acc_cue=body, tolerated=0.0)
    g_half, i_half = camera_share_gate(X, R, t0, FPS, acc_cue=body + 0.5 * a_cam, tolerated=0.0)
    g_full, i_full = camera_share_gate(X, R, t0, FPS, acc_cue=body + a_cam, tolerated=0.0)
    assert g_none < 0.3 and abs(g_blind - g_none) < 0.1 and i_blind["captured_share"] < 0.1
    assert abs(i_half["captured_share"] - 0.5) < 0.1 and g_blind < g_half < g_full
    assert g_full > 0.9 and i_full["captured_share"] > 0.9
    assert carried_share(np.zeros_like(a_cam), a_cam) == 0.0  # an undefined cue (zeroed frames) carries nothing


def test_camera_gate_tolerates_a_missed_share_up_to_the_cues_own_error():
    """The default tolerance (TOLERATED_MS = 3σ²): a missed share below it leaves the weight at exactly 1 (the
    cues come back bit-identical), a larger one lowers it, a camera-blind cue under strong shake most."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.features import camera_induced_dynamics
    from htd_refine.cues.gate import TOLERATED_MS, camera_share_gate

    X, _, _, rng = _scene()
    T = len(X)
    t0 = np.zeros((T, 3))
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    for deg, want_one in ((0.1, True), (2.0, False)):
        R = Rotation.from_rotvec(np.deg2rad(deg) * shake / shake.std()).as_matrix()
        _, a_cam = camera_induced_dynamics(X, R, t0, FPS)
        ms = float(np.mean(np.sum(a_cam[1:-1] ** 2, -1)))
        g, _ = camera_share_gate(X, R, t0, FPS, acc_cue=np.zeros_like(a_cam) + 1e-3)
        assert (g == 1.0) == want_one and (ms < TOLERATED_MS) == want_one
        if not want_one:
            assert g < 0.5 and g >= camera_share_gate(X, R, t0, FPS)[0]  # never below round 2's


def test_adaptive_gate_uses_round_2s_gate_for_a_smooth_init_and_the_tolerant_one_for_a_rough_init():
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.gate import ROUGH_INIT, camera_share_gate, gate_cues
    from htd_refine.cues.roughness import init_roughness

    X, _, _, rng = _scene()
    T = len(X)
    t0 = np.zeros((T, 3))
    I3 = np.tile(np.eye(3), (T, 1, 1))
    rough = X + rng.normal(0, 0.05, X.shape)  # 5 cm of white noise per frame: ~100 m/s² of acceleration
    assert init_roughness(X, I3, t0, FPS) < 1.0 < ROUGH_INIT < init_roughness(rough, I3, t0, FPS)
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    R = Rotation.from_rotvec(np.deg2rad(0.4) * shake / shake.std()).as_matrix()
    cues = Cues(fps=FPS, acc=np.zeros((T, 17, 3), np.float32) + 1e-3)
    smooth_g = gate_cues(cues, "adaptive", X, R, t0, FPS).meta["gate"]
    rough_g = gate_cues(cues, "adaptive", rough, R, t0, FPS).meta["gate"]
    assert smooth_g["acc_gate"] == camera_share_gate(X, R, t0, FPS)[0] < 1.0  # round 2's, no tolerance
    assert "captured_share" in rough_g and rough_g["acc_gate"] >= smooth_g["acc_gate"]


def test_adaptive_gate_leaves_a_barely_accelerating_camera_bit_identical():
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.gate import NEGLIGIBLE_CUT, camera_share_gate, gate_cues

    X, _, _, rng = _scene()
    T = len(X)
    t0 = np.zeros((T, 3))
    drift = gaussian_filter1d(rng.normal(size=(T, 3)), 10.0, axis=0)  # a slow, smoothed camera wobble
    R = Rotation.from_rotvec(np.deg2rad(0.3) * drift / drift.std()).as_matrix()
    g_full = camera_share_gate(X, R, t0, FPS)[0]
    assert 1.0 - NEGLIGIBLE_CUT <= g_full < 1.0  # round 2's gate would nudge the weight
    cues = Cues(fps=FPS, acc=np.zeros((T, 17, 3), np.float32) + 1e-3)
    out = gate_cues(cues, "adaptive", X, R, t0, FPS)
    assert out.acc_conf is None and np.array_equal(out.acc, cues.acc) and out.meta["gate"]["acc_gate"] == 1.0
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)  # a real shake is still cut
    Rs = Rotation.from_rotvec(np.deg2rad(0.4) * shake / shake.std()).as_matrix()
    assert gate_cues(cues, "adaptive", X, Rs, t0, FPS).meta["gate"]["acc_gate"] < 1.0 - NEGLIGIBLE_CUT
