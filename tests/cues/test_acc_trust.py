"""Issue 27, round 5: input-side evidence on the acceleration cue (cues.acc_trust; fast, synthetic)."""
from __future__ import annotations

import numpy as np
import pytest

from htd_refine.cues.acc_trust import image_acc_residual, image_acceleration, vel_acc_inconsistency

FPS = 30.0
K = np.array([[1000.0, 0, 960], [0, 1000, 540], [0, 0, 1]])


def _motion(T=90, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    X = rng.normal(0, 0.3, (1, 17, 3)) + np.stack((0.5 * np.sin(2 * t), 0.1 * np.cos(3 * t), 4 + 0.3 * t), -1)[:, None]
    V = np.full_like(X, np.nan)
    V[1:] = np.diff(X, axis=0) * FPS
    A = np.full_like(X, np.nan)
    A[1:-1] = (X[2:] - 2 * X[1:-1] + X[:-2]) * FPS**2
    kp = np.einsum("ij,tnj->tni", K, X)
    return X, V, A, kp[..., :2] / kp[..., 2:], rng


def test_inconsistency_is_zero_for_one_motion_and_sees_a_wrong_acceleration():
    X, V, A, _, rng = _motion()
    inc = vel_acc_inconsistency(V, A, FPS)
    assert np.isnan(inc[0]).all() and np.isnan(inc[-1]).all()
    assert np.nanmax(inc) < 1e-9
    bad = A + rng.normal(0, 3.0, A.shape)
    assert 3.0 < np.sqrt(np.nanmean(vel_acc_inconsistency(V, bad, FPS) ** 2)) < 7.0  # ‖N(0, 3²·I₃)‖ RMS ≈ 5.2


def test_image_acceleration_is_the_projection_second_derivative():
    X, _, A, kp, _ = _motion()
    Vc = np.zeros_like(X)
    Vc[1:-1] = (X[2:] - X[:-2]) * FPS / 2
    a = image_acceleration(X[1:-1], Vc[1:-1], A[1:-1], K)
    fd = (kp[2:] - 2 * kp[1:-1] + kp[:-2]) * FPS**2
    assert np.allclose(a, fd, rtol=0.02, atol=2.0)


def test_image_residual_small_for_the_true_acceleration_large_for_a_missed_shake():
    X, _, A, kp, rng = _motion()
    Vc = np.zeros_like(X)
    Vc[1:-1] = (X[2:] - X[:-2]) * FPS / 2
    ok = image_acc_residual(kp, None, K, X, Vc, A, FPS)
    assert np.nanmean(ok) < 0.05 and np.isfinite(ok[5:-5]).all()
    shake = np.zeros_like(A)  # a 3 Hz camera-space shake of 2 m/s² the cue misses
    shake[..., 0] = 2.0 * np.sin(2 * np.pi * 3 * np.arange(len(A)) / FPS)[:, None]
    miss = image_acc_residual(kp, None, K, X, Vc, A - shake, FPS)
    assert 0.5 < np.nanmean(miss[5:-5]) < 2.0
    conf = np.ones(kp.shape[:2])
    conf[40:45, 3] = 0.1  # a joint the detector lost does not vote
    assert np.isnan(image_acc_residual(kp, conf, K, X, Vc, A, FPS)[41:44, 3]).all()


def test_consistent_gate_is_adaptive_times_a_per_joint_frame_consistency_weight():
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.acc_trust import INCONS_SCALE, consistency_weight
    from htd_refine.cues.cues import Cues
    from htd_refine.cues.gate import gate_cues

    X, V, A, _, rng = _motion()
    T = len(X)
    t0, I3 = np.zeros((T, 3)), np.tile(np.eye(3), (T, 1, 1))
    V0, A0 = np.nan_to_num(V).astype(np.float32), np.nan_to_num(A).astype(np.float32)
    good = Cues(fps=FPS, vel=V0, acc=A0)
    same = gate_cues(good, "consistent", X, I3, t0, FPS)  # one motion, still camera: the cues as they were
    assert same.acc_conf is None and same.meta["gate"]["acc_consistency_mean"] > 0.99
    few = A0.copy()
    few[30:32, 5] += 40.0  # one short event in one joint: the sequence's mean weight stays above 0.98 (the snap)
    assert gate_cues(Cues(fps=FPS, vel=V0, acc=few), "consistent", X, I3, t0, FPS).acc_conf is None
    bad_acc = A0.copy()
    bad_acc[30:40, 5:10] += 3 * INCONS_SCALE  # five joints' accelerations disagree with their velocities
    c = gate_cues(Cues(fps=FPS, vel=V0, acc=bad_acc), "consistent", X, I3, t0, FPS)
    assert np.all(c.acc_conf[31:39, 5:10] < 0.15) and c.acc_conf[31:39, 4].min() > 0.99  # only where it disagrees
    assert np.allclose(c.acc_conf[1:-1], consistency_weight(V0, bad_acc, FPS)[1:-1])
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)  # under shake: times the adaptive gate
    R = Rotation.from_rotvec(np.deg2rad(0.4) * shake / shake.std()).as_matrix()
    bad = Cues(fps=FPS, vel=V0, acc=bad_acc)
    ad = gate_cues(bad, "adaptive", X, R, t0, FPS)
    co = gate_cues(bad, "consistent", X, R, t0, FPS)
    assert ad.meta["gate"]["acc_gate"] < 1.0
    assert np.allclose(co.acc_conf[1:-1], (ad.acc_conf * consistency_weight(V0, bad_acc, FPS))[1:-1])
    alone = gate_cues(good, "consistent", X, R, t0, FPS, camera_aware=True)  # a camera-aware model: left alone
    assert alone.acc_conf is None and np.array_equal(alone.acc, good.acc)


def test_consistent_gate_bands_the_roughness_step(monkeypatch):
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    import htd_refine.cues.gate as gate
    from htd_refine.cues.cues import Cues

    assert gate._band_gate(0.8, {}, gate.ROUGH_INIT + 1e-9, 0.1)[0] == pytest.approx(0.1)
    assert gate._band_gate(0.8, {}, gate.ROUGH_BAND_END - 1e-9, 0.1)[0] == pytest.approx(0.8)
    X, V, A, _, rng = _motion()
    T = len(X)
    t0 = np.zeros((T, 3))
    shake = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    R = Rotation.from_rotvec(np.deg2rad(1.0) * shake / shake.std()).as_matrix()
    cues = Cues(fps=FPS, vel=np.nan_to_num(V).astype(np.float32), acc=np.nan_to_num(A).astype(np.float32))
    full = gate.camera_share_gate(X, R, t0, FPS)[0]
    tol = gate.camera_share_gate(X, R, t0, FPS, acc_cue=cues.acc)[0]
    assert full < tol
    for r, lo, hi in ((40.0, full, full), (60.0, full, tol), (90.0, tol, tol)):
        monkeypatch.setattr(gate, "init_roughness", lambda *a, r=r: r)
        g = gate.gate_cues(cues, "consistent", X, R, t0, FPS).meta["gate"]["acc_gate"]
        assert lo - 1e-9 <= g <= hi + 1e-9 and (r != 60.0 or full < g < tol)
        if r != 60.0:  # outside the band: "adaptive"'s weight
            assert g == pytest.approx(gate.gate_cues(cues, "adaptive", X, R, t0, FPS).meta["gate"]["acc_gate"])
