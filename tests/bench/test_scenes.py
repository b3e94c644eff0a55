"""Virtual cameras: the person stays in view, the camera is a proper rotation, seeds fix everything."""
import numpy as np
import pytest

from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import in_view_fraction, look_at, make_scene
from htd_refine.body.skeleton import SkeletonBody


@pytest.fixture(scope="module")
def gt():
    body = SkeletonBody(family="smplx")
    return gt_from_params(body, *synthetic_walk_params(150, 30.0, np.random.default_rng(3)), 30.0)


@pytest.mark.parametrize("kind", ["static", "moving"])
def test_person_in_view_and_proper_rotation(gt, kind):
    for seed in range(3):
        sc = make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(seed))
        assert in_view_fraction(gt.coco17, sc) > 0.9
        R = sc.R_w2c
        assert np.allclose(R @ np.transpose(R, (0, 2, 1)), np.eye(3), atol=1e-6)
        assert np.allclose(np.linalg.det(R), 1.0, atol=1e-6)
        w, h = sc.image_size
        assert sc.K[0, 0, 0] == pytest.approx(np.hypot(w, h)) and (w, h) in ((1920, 1080), (1080, 1920))
        # the camera is level-ish (OpenCV y points down in the world)
        assert (R[:, 1, 1] < -0.8).all()


@pytest.mark.parametrize("kind", ["static", "moving"])
def test_deterministic_under_seed(gt, kind):
    a = make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(7))
    b = make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(7))
    c = make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(8))
    assert np.array_equal(a.R_w2c, b.R_w2c) and np.array_equal(a.t_w2c, b.t_w2c)
    assert not np.allclose(a.t_w2c, c.t_w2c)


def test_static_is_static_and_moving_moves(gt):
    s = make_scene("static", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(0))
    m = make_scene("moving", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(0))
    assert np.ptp(s.centers, axis=0).max() < 1e-9
    assert np.ptp(m.centers, axis=0).max() > 1.0
    d = np.linalg.norm(s.centers[0] - gt.joints[:, 0].mean(0))
    assert 2.5 < d < 12.0 and 1.0 < s.centers[0, 1] < 2.0


def test_look_at_centres_the_target():
    R, t = look_at(np.array([[0.0, 1.5, -4.0]]), np.array([[0.0, 0.9, 0.0]]))
    pc = R[0] @ np.array([0.0, 0.9, 0.0]) + t[0]
    assert np.allclose(pc[:2], 0, atol=1e-9) and pc[2] > 0
