"""Floor evidence of the shape estimate (htd_refine.optim.shape_floor): planted-foot rays meeting y = 0 fix the
init's depth error, on a self-made walk whose feet stand on the floor."""
import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import SMPL_PARENTS, project, world_to_camera
from htd_refine.optim.camera import FROM_ROOTS
from htd_refine.optim.shape import estimate_shape
from htd_refine.optim.shape_floor import ray_depth_factor
from htd_refine.sequence import MotionSequence

T = 120
C = np.array([0.0, 1.5, 6.0])  # camera centre (m, world), looking along -z, 1.5 m above the floor


def _bones(body, betas):
    J = body.rest_joints(None if betas is None else torch.as_tensor(betas)).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


@pytest.fixture(scope="module")
def walk():
    """A slow walk of a subject with stature coefficient 1.7, its lower foot on y = 0 in every frame, filmed by a
    given camera; keypoints from the true body (1.5 px noise). Returns (true sequence with keypoints, body, betas)."""
    from htd_refine.bench.retarget import synthetic_walk_params

    rng = np.random.default_rng(3)
    body = SkeletonBody("smplx")
    go, bp, tr = synthetic_walk_params(T, 30.0, rng, speed_m_s=0.5, turn_deg_s=0.0)[:3]
    b = np.zeros(body.num_betas, np.float32)
    b[0] = 1.7
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t = -np.einsum("tij,j->ti", R, C)
    K = np.array([[1200.0, 0, 540], [0, 1200, 960], [0, 0, 1]])
    seq = MotionSequence(global_orient=go.astype(np.float32), body_pose=bp.astype(np.float32),
                         transl=tr.astype(np.float32), R_w2c=R.astype(np.float32), t_w2c=t.astype(np.float32),
                         K=K.astype(np.float32), fps=30.0, family="smplx", betas=b)
    out = pose_sequence(body, seq)
    lift = -out.feet[..., 1].min(dim=1).values.double().numpy()
    seq = seq.replace(transl=(tr + lift[:, None] * np.array([0.0, 1.0, 0.0])).astype(np.float32))
    cw = pose_sequence(body, seq).coco17.double().numpy()
    uv = project(world_to_camera(cw, R, t), K)
    kp = (uv + rng.normal(0, 1.5, uv.shape)).astype(np.float32)
    return seq.replace(kp2d=kp, kp2d_conf=np.full((T, 17), 0.9, np.float32), betas=None), body, b


def _far(seq, body, factor):
    """The init ``factor`` times too far along the camera rays (its 2D projection kept), camera unchanged."""
    pel = pose_sequence(body, seq).joints[:, 0].double().numpy()
    return seq.replace(transl=(seq.transl + (C + factor * (pel - C)) - pel).astype(np.float32))


def test_rays_of_planted_feet_recover_a_biased_init_depth(walk):
    """Posed with the subject's shape, the rays give the depth error within 0.5 %; with the mean shape (shorter legs,
    a lower ankle) within 2 %, which is why the estimator measures again with its refit."""
    seq, body, b_true = walk
    for factor in (1.0, 1.05):
        for betas, tol in ((torch.as_tensor(b_true), 0.005), (None, 0.02)):
            rd = ray_depth_factor(_far(seq, body, factor), body, np.arange(T), betas)
            assert not rd.reason and rd.frames >= 15, rd
            assert abs(rd.factor / factor - 1) < tol, (factor, rd)


def test_floor_evidence_recovers_the_stature_of_a_too_far_init(walk):
    """5 % too far: the 2D estimate takes it for a subject 5 % larger; the floor evidence measures it."""
    seq, body, b_true = walk
    far = _far(seq, body, 1.05)
    L = _bones(body, b_true)
    err = {}
    for fl in (False, True):
        est = estimate_shape(far, body, floor=fl)
        assert est.betas is not None, est.reason
        err[fl] = float(np.abs(_bones(body, est.betas) / L - 1).mean())
    assert err[True] < 0.03 < err[False], err
    assert "planted-foot rays meet the floor" in est.floor and abs(est.depth_factor - 1.05) < 0.02, est
    assert est.as_dict()["depth_factor"] == est.depth_factor


def test_without_floor_evidence_the_estimate_is_the_2d_one(walk):
    """A camera recovered from the roots (it moves with the init's depth), or no confident ankle: the old estimate,
    bit for bit, and the record says why; with floor off the record has no floor fields."""
    seq, body, _ = walk
    far = _far(seq, body, 1.05)
    assert not {"floor", "depth_factor"} & set(estimate_shape(far, body).as_dict())
    conf = far.kp2d_conf.copy()
    conf[:, 15:17] = 0.1
    for s, why in ((far.replace(meta={**far.meta, "camera": FROM_ROOTS}), "recovered from the roots"),
                   (far.replace(kp2d_conf=conf), "planted foot")):
        est = estimate_shape(s, body, floor=True)
        assert why in est.floor and est.depth_factor == 1.0, est.floor
        np.testing.assert_array_equal(est.betas, estimate_shape(s, body).betas)


def test_an_implausible_floor_depth_is_declined(walk):
    """Rays that put the init 20 % off (a world whose y = 0 is not this subject's floor): not used, said so."""
    seq, body, _ = walk
    far = _far(seq, body, 1.2)
    est = estimate_shape(far, body, floor=True)
    assert "not used" in est.floor and est.depth_factor == 1.0, est.floor
    np.testing.assert_array_equal(est.betas, estimate_shape(far, body).betas)
