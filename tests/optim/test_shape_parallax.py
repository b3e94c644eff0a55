"""Parallax evidence of the shape estimate (htd_refine.optim.shape_parallax): a planted foot seen from a given camera
that moves is triangulated, which measures the init's depth error without a ground, on a self-made walk."""
import numpy as np
import pytest
import torch

from htd_refine.conventions import SMPL_PARENTS
from htd_refine.optim.camera import FROM_ROOTS
from htd_refine.optim.shape import PARALLAX_RULE, estimate_shape, shape_for_input
from htd_refine.optim.shape_parallax import ParallaxDepth, ParallaxRule, _runs, parallax_depth_factor
from tests.helpers.shape_walk import standing, too_far

T = 120
SPEED = 1.0  # m/s: the camera trucks sideways (a hand-held camera walking with the subject)
GV = np.zeros(10, np.float32)  # coefficients of another model: the shape is estimated


def _bones(body, betas):
    J = body.rest_joints(None if betas is None else torch.as_tensor(betas)).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


@pytest.fixture(scope="module")
def trucking():
    """A subject standing, with one step sideways (two stances a foot), filmed by a camera trucking sideways at
    SPEED (tests/helpers/shape_walk.py)."""
    return standing(T, camera_speed=SPEED)


def test_stances_from_a_moving_camera_measure_the_init_depth(trucking):
    """An init 6 % too far and an exact one: the triangulated stances give each depth error within 2 % and within
    their own standard error, posed with the subject's shape; a static camera has no baseline and gives nothing,
    with the reason."""
    seq, body, b_true = trucking
    idx = np.arange(T)
    for factor in (1.0, 1.06):
        pd = parallax_depth_factor(too_far(seq, body, factor, camera_speed=SPEED), body, idx, torch.as_tensor(b_true))
        assert not pd.reason and pd.stances >= 2, pd
        assert abs(np.log(pd.factor / factor)) < min(0.02, pd.sigma) and pd.sigma < 0.05, (factor, pd)
    still, body, b_true = standing(T)
    pd = parallax_depth_factor(too_far(still, body, 1.06), body, idx, torch.as_tensor(b_true))
    assert pd.reason and pd.factor == 1.0 and pd.stances == 0, pd


def test_parallax_corrects_a_too_far_init_without_a_ground(trucking):
    """shape_for_input with no ground and no height, a given moving camera, an init 6 % too far: the 2D estimate takes
    it for a subject 6 % larger; with the parallax evidence the bones are nearer the truth and the line says so. An
    exact init stays within 1 %; a camera from the roots, or a static camera, gives the 2D estimate bit for bit, and
    the line says that the size then rests on the HMR's depth alone, and why (docs/results.md, "Body shape")."""
    seq, body, b_true = trucking
    L = _bones(body, b_true)
    far = too_far(seq, body, 1.06, camera_speed=SPEED).replace(betas=GV)
    plain, _ = shape_for_input(far, body, parallax=False)
    out, msg = shape_for_input(far, body, parallax=True)
    e_plain = np.abs(_bones(body, plain.betas) / L - 1).mean()
    e_par = np.abs(_bones(body, out.betas) / L - 1).mean()
    assert e_plain > 0.04 and e_par < e_plain - 0.015, (e_par, e_plain, msg)
    assert "stances triangulated" in msg and msg.endswith("corrected") and "depth alone" not in msg, msg
    assert "size" not in out.meta["shape"]
    exact, msg = shape_for_input(seq.replace(betas=GV), body, parallax=True)
    assert np.abs(_bones(body, exact.betas) / L - 1).mean() < 0.01, msg
    roots = far.replace(meta={**far.meta, "camera": FROM_ROOTS})
    from_roots, msg = shape_for_input(roots, body, parallax=True)
    np.testing.assert_array_equal(from_roots.betas, shape_for_input(roots, body, parallax=False)[0].betas)
    assert msg.count("\n") == 0 and msg.endswith("size from the HMR's depth alone (the camera is recovered from the "
                                                  "roots; --height M measures it)"), msg
    still, body, _ = standing(T)
    s_far = too_far(still, body, 1.06).replace(betas=GV)
    kept, msg = shape_for_input(s_far, body, parallax=True)
    assert "depth alone (no ground, and the camera gives no baseline" in msg, msg
    assert kept.meta["shape"]["size"] in msg
    np.testing.assert_array_equal(kept.betas, shape_for_input(s_far, body, parallax=False)[0].betas)
    assert "no stance seen from a moving camera" in kept.meta["shape"]["parallax"]


def test_a_ground_or_a_height_takes_precedence(trucking):
    """With a ground given the floor evidence is used, not the parallax; with a height, neither."""
    seq, body, _ = trucking
    far = too_far(seq, body, 1.06, camera_speed=SPEED).replace(betas=GV)
    g, _ = shape_for_input(far, body, ground=0.0, parallax=True)
    assert "parallax" not in g.meta["shape"] and "floor" in g.meta["shape"]
    h, _ = shape_for_input(far, body, height=1.8, parallax=True)
    assert "parallax" not in h.meta["shape"]
    assert "parallax" not in estimate_shape(far, body).as_dict()


def test_the_parallax_rule_weighs_the_factor_by_its_error():
    """A factor within its own noise is not applied; a precise one more than a vague one, never beyond itself; a
    factor beyond ±10 % (no init's depth error), or a single stance, is not used."""
    rule = ParallaxRule()
    lk = {s: np.log(rule.applied(ParallaxDepth(factor=0.95, sigma=s, stances=6))) for s in (0.005, 0.02, 0.05)}
    assert np.log(0.95) < lk[0.005] < lk[0.02] < lk[0.05] <= 0, lk
    assert rule.applied(ParallaxDepth(factor=1.003, sigma=0.01, stances=6)) == 1.0
    assert rule.applied(ParallaxDepth(factor=1.2, sigma=0.005, stances=6)) == 1.0
    assert rule.applied(ParallaxDepth(factor=0.95, sigma=0.005, stances=1)) == 1.0
    assert PARALLAX_RULE == ParallaxRule()


def test_a_frozen_keypoint_under_a_static_camera_gives_no_evidence_and_no_error():
    """Keypoints held at one pixel (a tracker's frozen detection) under a static camera: every ray is the same line (a
    singular triangulation); the estimate says there is no stance from a moving camera and keeps the 2D one."""
    still, body, b_true = standing(T)
    kp = np.repeat(still.kp2d[:1], T, 0)
    pd = parallax_depth_factor(still.replace(kp2d=kp), body, np.arange(T), torch.as_tensor(b_true))
    assert pd.reason and pd.stances == 0, pd
    # a camera that moves along its own axis toward a frozen keypoint: rays through one pixel, also parallel
    far = too_far(still, body, 1.06).replace(kp2d=kp, t_w2c=(still.t_w2c + np.linspace(0, 0.3, T)[:, None]
                                                                * np.array([0, 0, 1], np.float32)).astype(np.float32))
    pd = parallax_depth_factor(far, body, np.arange(T), torch.as_tensor(b_true))
    assert np.isfinite(pd.factor) and np.isfinite(pd.sigma) or pd.reason, pd


def test_runs_split_at_gaps():
    m = np.array([1, 1, 1, 0, 1, 1, 1, 1, 1, 1], bool)
    assert [r.tolist() for r in _runs(m, 3)] == [[0, 1, 2], [4, 5, 6, 7, 8, 9]]
    assert [r.tolist() for r in _runs(m, 3, breaks=[7])] == [[0, 1, 2], [4, 5, 6], [7, 8, 9]]


def test_trim_drops_the_end_rows_where_the_foot_moved():
    """``ParallaxRule(trim=True)`` (off by default; round 11's negative on the dev pool): a piece whose last rows see
    the ankle lift and move fails the 4 px miss; trimmed, its still rows are triangulated at the true depth, and a
    piece whose rays meet is not trimmed."""
    from htd_refine.conventions import world_to_camera
    from htd_refine.optim.shape_parallax import _stance

    n, f = 16, 1000.0
    R = np.tile(np.eye(3), (n, 1, 1))
    c = np.stack([np.linspace(0.0, 0.6, n), np.zeros(n), np.zeros(n)], 1)  # the camera trucks 0.6 m along x
    t = -np.einsum("tij,tj->ti", R, c)
    K = np.tile(np.array([[f, 0, 500], [0, f, 500], [0, 0, 1.0]]), (n, 1, 1))
    P = np.tile([0.3, 1.0, 4.0], (n, 1))
    P[12:] += np.array([0.0, -0.05, 0.08]) * np.arange(1, n - 11)[:, None]  # the heel lifts, the foot moves on
    z = world_to_camera(P, R, t)[:, 2]
    d_w = (P - c) / z[:, None]  # rays scaled to camera depth 1 (R = I)
    run = np.arange(n)
    assert _stance(run, c, d_w, z, R, t, K, 1.0, 4.0, 2.0) is None
    st = _stance(run, c, d_w, z, R, t, K, 1.0, 4.0, 2.0, trim=True)
    assert st is not None and st["rows"][-1] <= 12 and len(st["rows"]) >= 6, st
    assert abs(st["log_factor"]) < 1e-3 and st["miss_px"] < 4.0, st
    still = _stance(run[:12], c, d_w, z, R, t, K, 1.0, 4.0, 2.0, trim=True)
    assert still is not None and len(still["rows"]) == 12


def test_transport_carries_the_factor_by_the_size_variation():
    """``ParallaxRule(transport=True)`` (off by default; round 11's negative): stances at frames whose 2D size factor
    is 1.00 while most frames' is 1.05 (an init whose depth error grows away from the stances) give the factor times
    1.05; too few measured frames leave it as it is."""
    from htd_refine.optim.shape_depth import _transported

    fs = np.full(100, 1.05)
    fs[:20] = 1.0
    pd = ParallaxDepth(factor=0.98, sigma=0.01, stances=3, frames=20, rows=tuple(range(20)))
    assert abs(_transported(pd, fs).factor - 0.98 * 1.05) < 1e-9
    assert _transported(pd, np.full(100, np.nan)).factor == 0.98
