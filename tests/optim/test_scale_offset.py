"""The scale guard on short clips whose init is off its keypoints (optim/scale.py, issue 25).

A layout scale about the first camera moves the body along its rays and leaves its 2D centroid
where it was; an init off its keypoints has a camera-space offset, whose depth part alone makes
the body look too near or too far but leaves the camera-space velocities as they are. On a moving
camera's clip under 4 s an off-centre init keeps its scale unless the velocity cue confirms it (the
robust start removes the offset). Set-up of
tests/optim/conftest.py (slam_setup), cut to 45 frames (the stress benchmark's short clips).
"""
import numpy as np
import pytest
import torch

from htd_refine.bench.simulate import apply_camera_source
from htd_refine.bench.stress import camera_space_offset
from htd_refine.optim.robust_start import START_GATE
from htd_refine.optim.scale import estimate_scale

SL = slice(20, 65)  # 45 frames = 1.5 s: long enough to be calibrated at all


def _cut(seq, cues):
    keys = [k for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K")
            if k != "K" or np.ndim(seq.K) == 3]
    s = seq.replace(**{k: np.asarray(getattr(seq, k))[SL] for k in keys})
    ckeys = [k for k in ("kp2d", "kp2d_conf", "vel", "vel_conf", "acc", "acc_conf") if getattr(cues, k) is not None]
    c = cues.replace(**{k: np.asarray(getattr(cues, k))[SL] for k in ckeys})
    return s, c


def _estimate(body, seq, cues, **kw):
    d = seq.torch()
    with torch.no_grad():
        o = body(d["global_orient"], d["body_pose"], d["transl"])
    return estimate_scale(o.coco17, o.joints[:, 0], d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), seq.fps,
                          None if cues.vel_conf is None else torch.as_tensor(cues.vel_conf), kp2d=cues.kp2d,
                          kp2d_conf=cues.kp2d_conf, K=d["K"], **kw)


@pytest.mark.parametrize("offset", [[0.5, 0.2, -0.8], [-0.4, 0.3, 0.9]], ids=["near", "far"])
def test_off_centre_short_clip_under_an_exact_camera_keeps_its_scale(slam_setup, offset):
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "exact", np.random.default_rng(40), body.rest_pelvis().numpy())
    s, c = _cut(camera_space_offset(init, np.array(offset)), cues)
    unguarded = _estimate(body, s, c, guard=False)
    assert abs(np.log(unguarded.scale)) > 0.1, unguarded  # keypoint size alone would rescale the exact layout
    assert "off its keypoints" not in _estimate(body, s, c).reason  # off by default (docs/benchmark.md)
    res = _estimate(body, s, c, off_centre_check=True)
    assert res.scale == 1.0 and "off its keypoints" in res.reason, res
    assert res.evidence["centroid_misfit_rel"] > START_GATE and res.evidence["velocity_gain"] < 0.5


def test_a_pure_layout_scale_keeps_the_init_centred(slam_setup):
    """A SLAM layout ×1.3 without offset: the centroid test does not decline it (the other tests decide)."""
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "slam", np.random.default_rng(40), body.rest_pelvis().numpy(), scale=1.3)
    s, c = _cut(init, cues)
    res = _estimate(body, s, c, off_centre_check=True)
    assert res.evidence["centroid_misfit_rel"] < START_GATE, res
    assert "off its keypoints" not in res.reason, res
