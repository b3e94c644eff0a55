"""Body shape from the input's 2D keypoints (htd_refine.optim.shape) on a self-made walk."""
import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import SMPL_PARENTS, project, world_to_camera
from htd_refine.optim.shape import estimate_shape, shape_for_input
from htd_refine.sequence import MotionSequence

T = 90


def _bones(body, betas):
    J = body.rest_joints(None if betas is None else torch.as_tensor(betas)).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


def _walk(stature_beta: float, seed=0):
    """A walk whose keypoints come from a subject with stature coefficient ``stature_beta``; the init is the
    same motion with SMPL-X betas the open body cannot use (10), placed at the true depth."""
    from htd_refine.bench.retarget import synthetic_walk_params

    rng = np.random.default_rng(seed)
    body = SkeletonBody("smplx")
    go, bp, tr = synthetic_walk_params(T, 30.0, rng)[:3]
    b = np.zeros(body.num_betas, np.float32)
    b[0] = stature_beta
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1)).astype(np.float32)
    t = (-np.einsum("tij,j->ti", R, np.array([0.0, 1.0, 5.0]))).astype(np.float32)
    K = np.array([[1200.0, 0, 540], [0, 1200, 960], [0, 0, 1]], np.float32)
    true = MotionSequence(
        global_orient=go.astype(np.float32),
        body_pose=bp.astype(np.float32),
        transl=tr.astype(np.float32),
        R_w2c=R,
        t_w2c=t,
        K=K,
        fps=30.0,
        family="smplx",
        betas=b,
    )
    cw = pose_sequence(body, true).coco17.double()
    uv = project(world_to_camera(cw, torch.as_tensor(R, dtype=torch.float64), torch.as_tensor(t, dtype=torch.float64)),
                 torch.as_tensor(K, dtype=torch.float64)).numpy()
    kp = (uv + rng.normal(0, 1.5, uv.shape)).astype(np.float32)
    init = true.replace(
        betas=np.linspace(-1, 1, 10).astype(np.float32),
        kp2d=kp,
        kp2d_conf=np.full((T, 17), 0.9, np.float32),
        meta={"source": "walk"},
    )
    return init, body, b


@pytest.mark.parametrize("beta", [-1.7, 1.7])
def test_a_short_or_tall_subject_is_measured(beta):
    init, body, b_true = _walk(beta)
    est = estimate_shape(init, body)
    assert est.betas is not None, est.reason
    rel = np.abs(_bones(body, est.betas) / _bones(body, b_true) - 1)
    assert rel.mean() < 0.03, (rel.mean(), est.stature)
    assert abs(_bones(body, b_true).mean() / _bones(body, None).mean() - 1) > 0.08  # the subject is far from the mean


def test_mean_subject_keeps_the_mean_shape_and_one_line_says_so():
    init, body, _ = _walk(0.0)
    seq, msg = shape_for_input(init, body)
    assert seq.betas is None and "dead band" in msg and msg.startswith("shape: the input's 10 SMPLX")
    np.testing.assert_array_equal(seq.meta["source_betas"], init.betas)


def test_usable_or_absent_betas_are_left_alone_and_no_keypoints_says_so():
    init, body, _ = _walk(1.7)
    for b in (None, np.zeros(6, np.float32)):
        s, msg = shape_for_input(init.replace(betas=b), body)
        assert msg is None and s.betas is b
    s, msg = shape_for_input(init.replace(kp2d=None, kp2d_conf=None), body)
    assert s.betas is None and "no 2D keypoints" in msg


def test_degenerate_keypoints_give_the_mean_shape_not_nan():
    """Keypoints that sit on one point (or far off the body) measure no bone: the mean shape, never NaN betas."""
    init, body, _ = _walk(1.7)
    for kp in (np.full_like(init.kp2d, 500.0), init.kp2d * 50.0):
        est = estimate_shape(init.replace(kp2d=kp), body)
        assert est.betas is None and "bones" in est.reason, est.reason


def test_one_bone_the_init_cannot_measure_does_not_pull_the_stature():
    """Shoulder keypoints 25 % too close together (what a lagging yaw does to a GVHMR-like init's shoulder
    width): the Cauchy-weighted fit keeps the subject's size, plain least squares is pulled down."""
    init, body, b_true = _walk(1.7)
    kp = init.kp2d.copy()
    mid = 0.5 * (kp[:, 5] + kp[:, 6])
    kp[:, 5], kp[:, 6] = mid + 0.75 * (kp[:, 5] - mid), mid + 0.75 * (kp[:, 6] - mid)
    L_true = _bones(body, b_true)
    err = {}
    for robust in (0.0, 0.03):
        est = estimate_shape(init.replace(kp2d=kp), body, robust=robust)
        assert est.betas is not None, est.reason
        err[robust] = float(np.abs(_bones(body, est.betas) / L_true - 1).mean())
    assert err[0.03] < 0.02 and err[0.03] < 0.7 * err[0.0], err


def test_a_too_near_init_is_not_taken_for_a_small_subject():
    """The init 4 % too near along its rays (an HMR depth bias; the projection kept): the 2D bone factors of
    every bone shrink by 4 %, which a uniform size cannot tell from a smaller subject, but the shape space's
    proportions (shins grow faster than thighs with stature) can. The fit with a free depth factor under its
    prior (``depth_prior=0.1``, opt-in) lands nearer the truth than the fit that takes the init's depth as
    exact (``depth_prior=0``, the default)."""
    init, body, b_true = _walk(1.7)
    pel = pose_sequence(body, init.replace(betas=None)).joints[:, 0].double().numpy()
    c = np.array([0.0, 1.0, 5.0])  # the camera centre of _walk
    near = init.replace(transl=(init.transl + (c + 0.96 * (pel - c)) - pel).astype(np.float32))
    L_true = _bones(body, b_true)
    err = {}
    for dp in (0.0, 0.1):
        est = estimate_shape(near, body, depth_prior=dp)
        assert est.betas is not None, est.reason
        err[dp] = float(np.abs(_bones(body, est.betas) / L_true - 1).mean())
    assert err[0.1] < 0.8 * err[0.0], err
