"""Scale calibration recovers a known metric scale error of the world layout."""
import numpy as np
import pytest
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim.scale import apply_scale, estimate_scale
from tests.helpers.walks import exact_cues, make_walk

BODY = SkeletonBody("smpl")
J0 = BODY.rest_pelvis().numpy()


def estimate(seq, cues, **kw):
    d = seq.torch()
    with torch.no_grad():
        o = BODY(d["global_orient"], d["body_pose"], d["transl"])
    return estimate_scale(o.coco17, o.joints[:, 0], d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), seq.fps, **kw)


@pytest.mark.parametrize("mode", ["layout", "camera"])
@pytest.mark.parametrize("err", [0.7, 1.35])
def test_known_scale_recovered(mode, err):
    clean = make_walk(120)
    cues = exact_cues(BODY, clean)
    wrong = apply_scale(clean, J0, err, mode)
    res = estimate(wrong, cues, mode=mode)
    assert res.scale == pytest.approx(1 / err, rel=2e-3), res
    assert not res.clamped
    fixed = apply_scale(wrong, J0, res.scale, mode)
    # camera centres and root come back to the clean layout (up to the 0.2 % estimate)
    np.testing.assert_allclose(fixed.t_w2c, clean.t_w2c, atol=0.02)
    np.testing.assert_allclose(fixed.transl, clean.transl, atol=0.02)


def test_scale_with_jittery_init():
    clean = make_walk(150)
    cues = exact_cues(BODY, clean)
    noisy = make_walk(150, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    res = estimate(apply_scale(noisy, J0, 1.25), cues)
    assert res.scale == pytest.approx(0.8, rel=0.03), res


def test_clamped_and_dead_band():
    clean = make_walk(120)
    cues = exact_cues(BODY, clean)
    res = estimate(apply_scale(clean, J0, 3.0), cues)
    assert res.clamped and res.scale == pytest.approx(0.5, rel=1e-3) and "bound" in res.reason
    res = estimate(apply_scale(clean, J0, 1.01), cues)
    assert res.scale == 1.0 and "dead band" in res.reason


def test_static_scene_keeps_scale():
    """Static camera, static body: the speeds do not depend on s, so s stays 1."""
    seq = make_walk(60)
    T = seq.num_frames
    seq = seq.replace(body_pose=np.repeat(seq.body_pose[:1], T, 0), transl=np.repeat(seq.transl[:1], T, 0),
                      global_orient=np.repeat(seq.global_orient[:1], T, 0),
                      R_w2c=np.repeat(seq.R_w2c[:1], T, 0), t_w2c=np.repeat(seq.t_w2c[:1], T, 0))
    cues = exact_cues(BODY, seq)
    res = estimate(seq, cues)
    assert res.scale == 1.0


def test_apply_scale_keeps_first_camera_and_camera_to_pelvis_direction():
    seq = make_walk(30)
    s = apply_scale(seq, J0, 1.5, "layout")
    np.testing.assert_allclose(s.t_w2c[0], seq.t_w2c[0], atol=1e-6)
    C = lambda q: -np.einsum("tji,tj->ti", q.R_w2c, q.t_w2c)  # noqa: E731
    v0, v1 = seq.transl + J0 - C(seq), s.transl + J0 - C(s)
    np.testing.assert_allclose(v1, 1.5 * v0, atol=1e-4)
    with pytest.raises(ValueError, match="scale mode"):
        apply_scale(seq, J0, 1.5, "bogus")
