"""Metrics pinned on cases whose value is known by hand."""

import numpy as np
import pytest

from htd_refine.metrics import (
    METRIC_KEYS,
    accel_2d,
    aggregate,
    compute_motion_metrics,
    evaluate_motion,
    foot_sliding,
    jitter,
    mpjae,
    mpjpe,
    mpjve,
    pa_mpjpe,
    pce,
    pce_range,
    pck,
    rte,
    to_camera,
    umeyama,
    w_mpjpe,
    wa_mpjpe,
)


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return quat_to_matrix(np.array([w, x, y, z]))


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def horn_similarity(src, dst):
    """Independent reference: Horn's (1987) unit-quaternion solution for R, then LS scale."""
    mx, my = src.mean(0), dst.mean(0)
    a, b = src - mx, dst - my
    S = a.T @ b  # S[i, j] = sum x_i y_j
    sxx, sxy, sxz = S[0]
    syx, syy, syz = S[1]
    szx, szy, szz = S[2]
    N = np.array(
        [
            [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
            [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
            [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
            [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
        ]
    )
    evals, evecs = np.linalg.eigh(N)
    R = quat_to_matrix(evecs[:, np.argmax(evals)])
    s = np.sum(b * (a @ R.T)) / np.sum(a * a)
    t = my - s * R @ mx
    return s, R, t


# --------------------------------------------------------------------------- alignment


def test_umeyama_recovers_known_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 3))
    R, s, t = random_rotation(rng), 1.7, np.array([0.3, -2.0, 5.0])
    dst = s * src @ R.T + t
    sim = umeyama(src, dst)
    np.testing.assert_allclose(sim.R, R, atol=1e-9)
    np.testing.assert_allclose(sim.scale, s, atol=1e-9)
    np.testing.assert_allclose(sim.t, t, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_umeyama_matches_independent_horn_solution(seed):
    rng = np.random.default_rng(seed)
    src = rng.normal(size=(30, 3))
    dst = rng.uniform(0.5, 2.0) * src @ random_rotation(rng).T + rng.normal(size=3)
    dst = dst + 0.2 * rng.normal(size=dst.shape)  # noisy, so the fit is non-trivial
    s_ref, R_ref, t_ref = horn_similarity(src, dst)
    sim = umeyama(src, dst)
    np.testing.assert_allclose(sim.R, R_ref, atol=1e-6)
    np.testing.assert_allclose(sim.scale, s_ref, atol=1e-6)
    np.testing.assert_allclose(sim.t, t_ref, atol=1e-6)


def test_umeyama_returns_proper_rotation_for_reflected_data():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(20, 3))
    dst = src * np.array([-1.0, 1.0, 1.0])  # a mirror image: best fit must not reflect
    sim = umeyama(src, dst)
    assert np.linalg.det(sim.R) == pytest.approx(1.0)


def test_umeyama_batched_equals_loop_and_rigid_has_unit_scale():
    rng = np.random.default_rng(2)
    src, dst = rng.normal(size=(4, 10, 3)), rng.normal(size=(4, 10, 3))
    batched = umeyama(src, dst)
    for i in range(4):
        single = umeyama(src[i], dst[i])
        np.testing.assert_allclose(batched.R[i], single.R, atol=1e-12)
        np.testing.assert_allclose(batched.scale[i], single.scale, atol=1e-12)
    assert np.all(umeyama(src, dst, with_scale=False).scale == 1.0)


# --------------------------------------------------------------------------- motion


def test_jitter_of_cubic_is_analytic_third_derivative_over_ten():
    fps, c = 30.0, 0.8
    t = np.arange(40) / fps
    rng = np.random.default_rng(3)
    # c t^3 along x plus per-joint quadratic terms, which have zero third derivative.
    joints = rng.normal(size=(1, 5, 3)) + rng.normal(size=(1, 5, 3)) * t[:, None, None] ** 2
    joints[..., 0] += c * t[:, None] ** 3
    values = jitter(joints, fps, per_frame=True)
    assert values.shape == (37,)
    np.testing.assert_allclose(values, 6 * c / 10, rtol=1e-6)
    assert jitter(joints, fps) == pytest.approx(6 * c / 10, rel=1e-6)


def test_velocity_and_acceleration_errors_constant_velocity():
    fps = 30.0
    t = np.arange(20)[:, None, None] / fps
    gt = np.random.default_rng(4).normal(size=(1, 6, 3)) + t * np.array([1.0, 0.0, 0.0])
    pred = gt + t * np.array([0.0, 0.3, 0.4])  # a constant velocity error of 0.5 m/s
    assert mpjve(pred, gt, fps) == pytest.approx(0.5)
    assert mpjve(pred, gt, fps, squared=True) == pytest.approx(0.25)
    assert mpjae(pred, gt, fps) == pytest.approx(0.0, abs=1e-9)
    shifted = gt + np.array([0.1, -0.2, 0.3])
    assert mpjve(shifted, gt, fps) == pytest.approx(0.0, abs=1e-9)
    assert mpjae(shifted, gt, fps) == pytest.approx(0.0, abs=1e-9)
    assert mpjve(pred, gt, fps, per_frame=True).shape == (19,)
    assert mpjae(pred, gt, fps, per_frame=True).shape == (18,)


def test_mpjae_known_value_and_squared_form():
    fps = 10.0
    gt = np.zeros((5, 2, 3))
    pred = gt.copy()
    pred[2, :, 2] = 0.01  # a 1 cm spike: second differences 1, -2, 1 cm/frame^2
    # |a| = (0.01, 0.02, 0.01) m * fps^2 -> (1, 2, 1) m/s^2
    assert mpjae(pred, gt, fps) == pytest.approx(4.0 / 3.0)
    assert mpjae(pred, gt, fps, squared=True) == pytest.approx(6.0 / 3.0)


def test_mpjpe_known_offset():
    gt = np.random.default_rng(5).normal(size=(7, 24, 3))
    assert mpjpe(gt + np.array([0.03, 0.04, 0.0]), gt) == pytest.approx(50.0)


@pytest.mark.parametrize("T", [250, 201, 100, 7])
@pytest.mark.parametrize("J", [24, 22])
def test_world_mpjpe_zero_under_similarity(T, J):
    rng = np.random.default_rng(T + J)
    gt = rng.normal(size=(T, J, 3))
    pred = 0.8 * gt @ random_rotation(rng).T + np.array([1.0, 2.0, -3.0])
    assert wa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert w_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert wa_mpjpe(pred, gt, per_frame=True).shape == (T,)


def test_w_mpjpe_penalises_drift_after_the_two_fit_frames():
    rng = np.random.default_rng(6)
    gt = rng.normal(size=(100, 22, 3))
    pred = gt.copy()
    pred[2:] += np.array([0.1, 0.0, 0.0])  # 10 cm jump after the two fit frames
    per_frame = w_mpjpe(pred, gt, per_frame=True)
    np.testing.assert_allclose(per_frame[:2], 0.0, atol=1e-6)
    np.testing.assert_allclose(per_frame[2:], 100.0, atol=1e-6)
    assert w_mpjpe(pred, gt) == pytest.approx(98.0)
    assert wa_mpjpe(pred, gt) < w_mpjpe(pred, gt)


def test_world_mpjpe_chunks_are_aligned_independently():
    rng = np.random.default_rng(7)
    gt = rng.normal(size=(230, 10, 3))
    pred = gt.copy()
    # A different similarity per 100-frame chunk (the last one partial) costs nothing.
    for k, start in enumerate(range(0, 230, 100)):
        pred[start : start + 100] = (1 + 0.1 * k) * gt[start : start + 100] @ random_rotation(rng).T + k
    assert wa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert w_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert wa_mpjpe(pred, gt, chunk=230) > 1.0


def test_foot_sliding_known_slide_during_contact():
    T = 11
    gt = np.zeros((T, 4, 3))
    gt[:, 1:, 0] = 0.05 * np.arange(T)[:, None]  # points 1..3 swing: 5 cm/frame, no contact
    pred = np.zeros((T, 4, 3))
    pred[:, 0, 2] = 0.002 * np.arange(T)  # point 0 slides 2 mm/frame while GT is planted
    pred[:, 1:, 1] = 0.3 * np.arange(T)[:, None]  # big motion off contact is ignored
    assert foot_sliding(pred, gt) == pytest.approx(2.0)
    per = foot_sliding(pred, gt, per_frame=True)
    assert per.shape == (T - 1, 4)
    assert np.isnan(per[:, 1:]).all()
    np.testing.assert_allclose(per[:, 0], 2.0)


def test_foot_sliding_threshold_is_strict_one_centimetre():
    gt = np.zeros((3, 4, 3))
    gt[:, :, 0] = np.array([0.0, 0.0099, 0.0199 + 0.0101])[:, None]  # steps 9.9 mm and 20.1 mm
    pred = gt.copy()
    pred[2:, :, 1] = 0.005
    per = foot_sliding(pred, gt, per_frame=True)
    assert np.isfinite(per[0]).all() and np.isnan(per[1]).all()


def test_rte_zero_under_rigid_transform_and_known_drift():
    rng = np.random.default_rng(8)
    gt = np.cumsum(rng.normal(size=(60, 24, 3)) * 0.01, axis=0)
    pred = gt @ random_rotation(rng).T + np.array([3.0, 0.0, -1.0])
    assert rte(pred, gt) == pytest.approx(0.0, abs=1e-8)
    # GT root walks 1 cm/frame along x; pred walks 2 cm/frame. Rigid alignment centres
    # both, leaving errors |u_i| = (2, 1, 0, 1, 2) cm over a 4 cm path: 30 %.
    g = np.zeros((5, 3, 3))
    g[:, 0, 0] = 0.01 * np.arange(5)
    p = g * 2.0
    assert rte(p, g) == pytest.approx(30.0)
    np.testing.assert_allclose(rte(p, g, per_frame=True), [50.0, 25.0, 0.0, 25.0, 50.0], atol=1e-9)
    assert np.isnan(rte(np.zeros((4, 3, 3)), np.zeros((4, 3, 3))))


def test_pa_mpjpe_invariant_to_per_frame_similarity_and_hip_param():
    rng = np.random.default_rng(9)
    gt = rng.normal(size=(6, 17, 3))
    pred = np.stack([rng.uniform(0.5, 2) * g @ random_rotation(rng).T + rng.normal(size=3) for g in gt])
    assert pa_mpjpe(pred, gt) == pytest.approx(0.0, abs=1e-6)
    assert pa_mpjpe(pred, gt, hip_indices=(11, 12)) == pytest.approx(0.0, abs=1e-6)
    noisy = gt + 0.01 * rng.normal(size=gt.shape)
    # Procrustes can only lower the error below the unaligned hip-centred one.
    assert 0 < pa_mpjpe(noisy, gt) < mpjpe(noisy, gt)


def test_to_camera_convention():
    R = np.repeat(random_rotation(np.random.default_rng(10))[None], 2, axis=0)
    t = np.array([[0.0, 0.0, 5.0], [1.0, 0.0, 0.0]])
    X = np.array([[[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0]]])
    cam = to_camera(X, R, t)
    np.testing.assert_allclose(cam[0, 0], R[0] @ X[0, 0] + t[0])
    np.testing.assert_allclose(cam[1, 0], t[1])


# --------------------------------------------------------------------------- 2D


def test_pck_counts_and_mask():
    gt = np.zeros((1, 6, 2))
    pred = np.zeros((1, 6, 2))
    pred[0, :, 0] = [0.0, 4.0, 5.0, 6.0, 10.0, 11.0]  # pixel errors
    assert pck(pred, gt, 5.0) == pytest.approx(50.0)  # 0, 4, 5
    assert pck(pred, gt, 10.0) == pytest.approx(500.0 / 6)  # all but 11
    mask = np.array([[True, True, True, True, True, False]])
    assert pck(pred, gt, 10.0, mask=mask) == pytest.approx(100.0)
    conf = np.array([[0.9, 0.9, 0.1, 0.9, 0.9, 0.9]])
    assert pck(pred, gt, 5.0, mask=conf, min_conf=0.5) == pytest.approx(40.0)


def test_accel_2d_known_spike_and_mask():
    gt = np.random.default_rng(11).normal(size=(5, 1, 2)) * 0 + np.arange(5)[:, None, None]
    pred = gt.copy()
    pred[2, 0, 0] += 1.0  # second differences of the error: 1, -2, 1 px
    assert accel_2d(pred, gt) == pytest.approx(4.0 / 3.0)
    mask = np.ones((5, 1), bool)
    mask[4] = False  # the last second difference needs frame 4
    assert accel_2d(pred, gt, mask=mask) == pytest.approx(1.5)
    assert accel_2d(gt + 3.0, gt) == pytest.approx(0.0)


# --------------------------------------------------------------------------- PCE


def test_pce_on_constructed_errors():
    gt = np.zeros(4)
    pred = np.array([0.005, 0.03, 0.07, 0.2])
    out = pce(pred, gt, r_min=-0.5, r_max=0.5)
    assert out == pytest.approx({0.10: 75.0, 0.05: 50.0, 0.01: 25.0})
    assert pce(np.array([0.1]), np.zeros(1), 0.0, 1.0, taus=(0.1,))[0.1] == 0.0  # strict <
    assert pce(np.array([np.nan]), np.zeros(1), 0.0, 1.0)[0.1] == 0.0


def test_pce_range_percentiles():
    values = np.linspace(0.0, 1.0, 100001).reshape(-1, 1)
    r_min, r_max = pce_range(values)
    assert r_min == pytest.approx(0.001)
    assert r_max == pytest.approx(0.999)


# --------------------------------------------------------------------------- aggregation


def test_aggregate_concatenates_then_means_with_masks_and_nan():
    a, b = np.array([1.0, 1.0, 1.0]), np.array([4.0])
    assert aggregate([a, b]) == pytest.approx(7.0 / 4.0)  # not the mean of means (2.5)
    assert aggregate([a, b], masks=[np.array([True, False, False]), None]) == pytest.approx(2.5)
    assert aggregate([np.array([[1.0, np.nan], [3.0, np.nan]])]) == pytest.approx(2.0)
    assert np.isnan(aggregate([np.full(3, np.nan)]))


def test_aggregate_pools_per_frame_metrics_like_one_long_sequence():
    rng = np.random.default_rng(12)
    gt = rng.normal(size=(10, 5, 3))
    pred = gt + 0.01 * rng.normal(size=gt.shape)
    whole = mpjpe(pred, gt)
    parts = [mpjpe(pred[:3], gt[:3], per_frame=True), mpjpe(pred[3:], gt[3:], per_frame=True)]
    assert aggregate(parts) == pytest.approx(whole)


# --------------------------------------------------------------------------- summary


def _walk(T=120, J=24, seed=13):
    rng = np.random.default_rng(seed)
    joints = np.cumsum(0.01 * rng.normal(size=(T, J, 3)), axis=0) + rng.normal(size=(1, J, 3))
    return joints


def _rotating_camera(T):
    ang = np.linspace(0, 1.5, T)
    R = np.zeros((T, 3, 3))
    R[:, 0, 0] = R[:, 2, 2] = np.cos(ang)
    R[:, 0, 2], R[:, 2, 0] = np.sin(ang), -np.sin(ang)
    R[:, 1, 1] = 1.0
    return R, np.tile([0.0, 0.0, 4.0], (T, 1))


def test_compute_motion_metrics_keys_and_perfect_prediction():
    gt = _walk()
    R, t = _rotating_camera(len(gt))
    planted = np.repeat(gt[:1, :4], len(gt), axis=0)  # feet in contact throughout
    seq = {"joints_world": gt, "feet_world": planted, "R_w2c": R, "t_w2c": t}
    out = compute_motion_metrics(seq, dict(seq), fps=30.0)
    assert list(out) == list(METRIC_KEYS)
    for key in METRIC_KEYS:
        if key != "jitter":
            assert out[key] == pytest.approx(0.0, abs=1e-6), key
    assert out["jitter"] > 0


def test_camera_metrics_use_camera_transform_and_notes():
    gt = _walk()
    pred = gt + np.array([0.2, 0.0, 0.0])  # constant world offset
    R, t = _rotating_camera(len(gt))
    world = evaluate_motion({"joints_world": pred}, {"joints_world": gt})
    assert world.metrics["mpjve"] == pytest.approx(0.0, abs=1e-9)
    assert any("world frame" in n for n in world.notes)
    assert np.isnan(world.metrics["fs"]) and any("feet_world" in n for n in world.notes)
    # In a rotating camera the same world offset becomes a time-varying camera-space error.
    one_side = evaluate_motion({"joints_world": pred}, {"joints_world": gt, "R_w2c": R, "t_w2c": t})
    assert one_side.metrics["mpjve"] > 0.01
    assert any("one side" in n for n in one_side.notes)
    both = evaluate_motion(
        {"joints_world": pred, "R_w2c": R, "t_w2c": t}, {"joints_world": gt, "R_w2c": R, "t_w2c": t}
    )
    assert both.metrics["mpjve"] == pytest.approx(one_side.metrics["mpjve"])
    assert both.notes == ("fs is NaN: feet_world missing from pred and gt",)
    assert both.per_frame["mpjve"].shape == (len(gt) - 1,)
