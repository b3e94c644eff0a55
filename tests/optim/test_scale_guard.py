"""The guarded scale calibration (optim/scale.py, issue 25): it cannot make a given camera worse.

On the SLAM test set-up of tests/optim/test_scale_slam.py (a hand-held camera, a TRAM-like init,
simulated PVA-like cues): exact cameras keep their scale within 2 %; SLAM layouts scaled by
×0.5, ×0.7, ×1.3 and ×2 are recovered within 5 % or declined with a reason; an exact camera whose
init sits 1 m too near the camera (keypoint size says ×1.3–1.4, the velocity cue says ×1) is not
rescaled; a short clip is not calibrated at all.
"""
import numpy as np
import pytest
import torch

from htd_refine.bench.simulate import apply_camera_source
from htd_refine.bench.stress import camera_space_offset
from htd_refine.optim.scale import estimate_scale


def _estimate(body, seq, cues, **kw):
    d = seq.torch()
    with torch.no_grad():
        o = body(d["global_orient"], d["body_pose"], d["transl"])
    return estimate_scale(o.coco17, o.joints[:, 0], d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), seq.fps,
                          None if cues.vel_conf is None else torch.as_tensor(cues.vel_conf), kp2d=cues.kp2d,
                          kp2d_conf=cues.kp2d_conf, K=d["K"], **kw)


def test_exact_camera_within_two_percent(slam_setup):
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "exact", np.random.default_rng(40), body.rest_pelvis().numpy())
    res = _estimate(body, init, cues)
    assert abs(res.scale - 1.0) <= 0.02, res


@pytest.mark.parametrize("layout_scale", [0.5, 0.7, 1.3, 2.0])
def test_slam_scales_recovered_or_declined(slam_setup, layout_scale):
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "slam", np.random.default_rng(40), body.rest_pelvis().numpy(),
                               scale=layout_scale)
    res = _estimate(body, init, cues)
    if res.scale == 1.0:
        assert res.reason.startswith("declined"), res
    else:
        assert res.scale * layout_scale == pytest.approx(1.0, abs=0.05), res
    ev = res.evidence
    assert {"candidate", "reprojection_px_at_1", "reprojection_px_at_scale", "velocity_gain", "velocity_scale"} <= set(
        ev
    )
    # on this clip every one of them is recovered
    assert res.scale != 1.0, res


def test_depth_offset_on_an_exact_moving_camera_is_not_a_layout_scale(slam_setup):
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "exact", np.random.default_rng(40), body.rest_pelvis().numpy())
    near = camera_space_offset(init, np.array([0.0, 0.0, -1.0]))
    unguarded = _estimate(body, near, cues, guard=False)
    assert unguarded.scale > 1.2  # keypoint size alone would rescale the exact camera's layout
    res = _estimate(body, near, cues)
    assert res.scale == 1.0 and res.reason.startswith("declined"), res
    assert res.evidence["camera_travel_m"] > 0.05


def test_short_clip_is_not_calibrated(slam_setup):
    """35 frames (the issue's ×1.75 case was 35 frames): no scale, whatever keypoint size says."""
    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "slam", np.random.default_rng(40), body.rest_pelvis().numpy(), scale=1.75)
    sl = slice(0, 35)
    short = init.replace(
        **{k: np.asarray(getattr(init, k))[sl] for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K")}
    )
    c = cues.replace(**{k: np.asarray(getattr(cues, k))[sl] for k in ("kp2d", "kp2d_conf", "vel", "acc")
                        if getattr(cues, k) is not None})
    res = _estimate(body, short, c)
    assert res.scale == 1.0 and "too short" in res.reason, res


@pytest.mark.parametrize("offset", [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]], ids=["near", "far"])
def test_depth_offset_end_to_end_is_fixed_by_the_start_not_by_a_scale(slam_setup, offset):
    """The issue's failure mode: keypoint size rescaled an exact hand-held camera (WA-MPJPE 77 -> 163 mm here)."""
    from htd_refine.optim import RefineConfig, ScaleConfig, SolverConfig, refine
    from tests.helpers.slam import _wa

    body, gt, scene, base, cues = slam_setup
    init = apply_camera_source(base, scene, "exact", np.random.default_rng(40), body.rest_pelvis().numpy())
    off = camera_space_offset(init, np.array(offset))
    new = refine(off, body, cues, RefineConfig(solver=SolverConfig(iters=60), progress=False))
    old = refine(off, body, cues, RefineConfig(solver=SolverConfig(iters=60), progress=False, guard=False,
                                               robust_start="off", scale=ScaleConfig(guard=False)))
    assert old.scale != 1.0 and new.scale == 1.0 and new.start["applied"], (old.scale, new.scale_info, new.start)
    wa0, wa_new, wa_old = (_wa(body, gt, scene, s) for s in (off, new.sequence, old.sequence))
    assert wa_new < 0.6 * wa0 and wa_new < 0.5 * wa_old, (wa0, wa_new, wa_old)


def test_an_agreed_short_clip_scale_is_declined_where_the_velocity_cue_finds_the_layout_metric():
    import torch

    from htd_refine.optim.scale_guard import _velocity_check

    g = torch.Generator().manual_seed(0)
    b = torch.randn(30, 1, 3, generator=g, dtype=torch.float64)
    w = torch.ones(30, 1, dtype=torch.float64)
    metric = (b.clone(), torch.zeros_like(b), b, w, 30)  # predicted displacements = the init's: estimate 1
    scaled = (1.25 * b, torch.zeros_like(b), b, w, 30)  # the cue asks for x1.25 too
    for terms, agreed, declined in ((metric, True, True), (metric, False, False), (scaled, True, False)):
        ev, fails = {}, []
        _velocity_check(terms, 1.25, False, 0.15, ev, fails, None, agreed=agreed)
        assert bool(fails) == declined, (agreed, fails, ev)
        assert ev.get("velocity_contradicts", False) == declined
