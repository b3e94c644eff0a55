"""optim/scale_motion: on short clips a layout scale keeps the body's projected path, a camera-space offset
shrinks it; the fit tells them apart, and a scale needs keypoint size and image motion to agree."""
import numpy as np
import pytest

from htd_refine.conventions import project
from htd_refine.optim.scale import ScaleResult
from htd_refine.optim.scale_motion import fit_layout_and_offset, motion_scale

T, FPS = 45, 30.0
K = np.array([[1000.0, 0.0, 640.0], [0.0, 1000.0, 360.0], [0.0, 0.0, 1.0]])


def _walk(lateral_mps=1.2, depth_mps=0.3, seed=0):
    """(camera-space COCO-17-like joints (T,17,3) m, pelvis (T,3) m): a body walking past a static camera."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    P = np.stack([-0.8 + lateral_mps * t, 0.1 + 0.0 * t, 4.0 + depth_mps * t], -1)
    limbs = rng.uniform(-0.25, 0.25, (17, 3)) * np.array([1.0, 3.0, 0.5])
    return P[:, None] + limbs[None], P


def _kp(J):
    return project(J, np.broadcast_to(K, (T, 3, 3)), 0.1, near="unit", full_k=True)


def _init(J, P, a=1.0, delta=(0.0, 0.0, 0.0)):
    """The init's joints and pelvis when its layout is ``a`` times the truth plus a camera-space offset."""
    Pi = a * P + np.asarray(delta)
    return J - P[:, None] + Pi[:, None], Pi


@pytest.mark.parametrize("a,delta", [(1.0, (0.4, -0.2, 0.8)), (1.4, (0.0, 0.0, 0.0)), (0.7, (0.3, 0.1, -0.3))])
def test_the_fit_recovers_layout_scale_and_offset(a, delta):
    J, P = _walk()
    Ji, Pi = _init(J, P, a, delta)
    fit = fit_layout_and_offset(Ji, Pi, K, _kp(J), None)
    assert fit is not None
    assert fit["sigma"] == pytest.approx(1.0 / a, rel=0.01), fit
    np.testing.assert_allclose(fit["delta_m"], -np.asarray(delta) / a, atol=0.02)
    assert fit["se"] < 0.01


def _res(k):
    return ScaleResult(scale=k, raw_scale=k, mode="layout", method="keypoint size", samples=T)


def test_a_depth_offset_that_looks_like_a_scale_is_declined():
    J, P = _walk()
    Ji, Pi = _init(J, P, 1.0, (0.0, 0.0, 0.9))  # 0.9 m too far: keypoint size alone asks for about x0.8
    out = motion_scale(_res(0.82), Ji, Pi, K, _kp(J), None)
    assert out.scale == 1.0 and "do not agree" in out.reason, out.reason
    assert out.evidence["motion_fit"]["sigma"] == pytest.approx(1.0, abs=0.01)


def test_a_layout_scale_is_kept_when_both_cues_agree():
    J, P = _walk()
    Ji, Pi = _init(J, P, 1.6, (0.3, 0.0, 0.6))  # a SLAM layout x1.6 plus an offset: keypoint size overshoots
    out = motion_scale(_res(0.5), Ji, Pi, K, _kp(J), None)
    assert out.scale == pytest.approx(np.sqrt(0.5 / 1.6), rel=0.02), out
    assert out.method == "keypoint size and motion"


def test_cues_that_point_opposite_ways_give_no_scale():
    J, P = _walk()
    Ji, Pi = _init(J, P, 0.8)
    out = motion_scale(_res(0.85), Ji, Pi, K, _kp(J), None)
    assert out.scale == 1.0 and "do not agree" in out.reason, out.reason


def test_a_body_that_does_not_move_in_camera_space_leaves_the_decision_alone():
    J, P = _walk(lateral_mps=0.0, depth_mps=0.0)  # a camera that tracks its subject: sigma not determined
    rng = np.random.default_rng(1)
    kp = _kp(J) + rng.normal(0, 2.0, (T, 17, 2))
    Ji, Pi = _init(J, P, 1.3)
    r = _res(0.77)
    out = motion_scale(r, Ji, Pi, K, kp, None)
    assert out is r and out.scale == 0.77 and out.method == "keypoint size"
    assert out.evidence["motion_fit"]["se"] > 0.05 * out.evidence["motion_fit"]["sigma"]


def test_too_few_keypoints_change_nothing():
    J, P = _walk()
    kp = np.full((T, 17, 2), np.nan)
    r = _res(1.3)
    assert motion_scale(r, J, P, K, kp, None) is r and r.scale == 1.3 and not r.evidence


def test_a_metric_layout_with_a_depth_offset_hands_all_the_depth_to_the_robust_start():
    from htd_refine.optim.robust_start import depth_deadband_for

    J, P = _walk()
    Ji, Pi = _init(J, P, 1.0, (0.0, 0.0, 0.9))
    out = motion_scale(_res(0.82), Ji, Pi, K, _kp(J), None)
    assert out.evidence.get("motion_metric") is True
    assert depth_deadband_for(out.evidence) == 0.0
    assert depth_deadband_for({}) == 0.3 and depth_deadband_for({"velocity_contradicts": True}) == 0.15
    # both cues calling for a scale: no such flag
    Ji, Pi = _init(J, P, 1.6)
    assert "motion_metric" not in motion_scale(_res(0.6), Ji, Pi, K, _kp(J), None).evidence


def test_cues_that_point_opposite_ways_hand_all_the_depth_to_the_robust_start():
    from htd_refine.optim.robust_start import depth_deadband_for

    J, P = _walk()
    Ji, Pi = _init(J, P, 0.8)  # image motion asks for x1.25, keypoint size (the init's depth) for x0.85
    out = motion_scale(_res(0.85), Ji, Pi, K, _kp(J), None)
    assert out.scale == 1.0 and out.evidence.get("motion_opposite") is True
    assert depth_deadband_for(out.evidence) == 0.0
    # the same side of 1, or keypoint size within the dead band: no such flag
    Ji, Pi = _init(J, P, 1.6)
    assert "motion_opposite" not in motion_scale(_res(0.6), Ji, Pi, K, _kp(J), None).evidence
    Ji, Pi = _init(J, P, 0.8)
    assert "motion_opposite" not in motion_scale(_res(0.97), Ji, Pi, K, _kp(J), None).evidence


def _unstable(parts, method="keypoint size"):
    r = ScaleResult(raw_scale=float(np.median(parts)), mode="layout", method=method, samples=T,
                    reason="unstable estimate: parts of the clip give ...")
    r.evidence = {"keypoint_size_parts": list(parts)}
    return r


@pytest.mark.parametrize("parts,want", [((0.59, 0.62, 0.69, 0.61), 0.69), ((1.45, 1.21, 1.6, 1.3), 1.21),
                                        ((0.94, 1.01, 1.11, 1.0), 1.0), ((0.8, 0.9, 0.95, 0.85), 1.0),
                                        ((0.3, 0.35, 0.4, 0.42), 0.5)])
def test_an_unstable_estimate_whose_parts_agree_on_the_side_gives_the_part_nearest_one(parts, want):
    from htd_refine.optim.scale_motion import conservative_scale

    out = conservative_scale(_unstable(parts))
    assert out.scale == pytest.approx(want), out
    assert (out.evidence.get("conservative_part") is not None) == (want != 1.0)


def test_the_part_nearest_one_leaves_other_decisions_alone():
    from htd_refine.optim.scale_motion import conservative_scale

    r = _unstable((0.59, 0.62, 0.69, 0.61), method="keypoint size and motion")  # sigma decided: not this rule
    assert conservative_scale(r).scale == 1.0
    r = _unstable((0.59, 0.62, 0.69, 0.61))
    r.reason = "within the dead band"
    assert conservative_scale(r).scale == 1.0


def test_on_a_moving_camera_keypoint_size_counts_at_most_a_bounded_multiple_of_sigma():
    from htd_refine.optim.scale_motion import MOTION_OVERSHOOT

    J, P = _walk()
    Ji, Pi = _init(J, P, 1 / 1.4)  # image motion asks for x1.4; keypoint size, inflated by an offset, for x2.2
    fixed = motion_scale(_res(2.2), Ji, Pi, K, _kp(J), None)
    moving = motion_scale(_res(2.2), Ji, Pi, K, _kp(J), None, moving=True)
    sig = moving.evidence["motion_fit"]["sigma"]
    assert fixed.scale == pytest.approx(np.sqrt(2.2 * sig), rel=1e-6) and "motion_overshoot" not in fixed.evidence
    assert moving.scale == pytest.approx(sig * np.exp(MOTION_OVERSHOOT / 2), rel=1e-6)
    assert moving.evidence["motion_overshoot"] is True
    # within the bound, or below 1: the geometric mean as before
    assert motion_scale(_res(1.6), Ji, Pi, K, _kp(J), None, moving=True).scale == pytest.approx(np.sqrt(1.6 * sig))


@pytest.mark.parametrize("se_rel,bounded", [(0.04, True), (0.01, False)])
def test_on_a_moving_camera_a_loosely_determined_sigma_counts_at_most_a_bounded_multiple_of_keypoint_size(
        monkeypatch, se_rel, bounded):
    from htd_refine.optim import scale_motion
    from htd_refine.optim.scale_motion import MOTION_OVERSHOOT, MOTION_SIGMA_LOOSE_SE

    assert 0.01 < MOTION_SIGMA_LOOSE_SE < 0.04
    sig, k = 2.4, 1.3  # stress seed 3's GVHMR-like moving/slam bow_active: σ stretched by a 3.3 m depth offset
    monkeypatch.setattr(scale_motion, "fit_layout_and_offset",
                        lambda *a, **kw: {"sigma": sig, "se": se_rel * sig, "delta_m": [0.0, 0.0, -3.3]})
    J, P = _walk()
    moving = motion_scale(_res(k), J, P, K, _kp(J), None, moving=True)
    fixed = motion_scale(_res(k), J, P, K, _kp(J), None)
    want = k * np.exp(MOTION_OVERSHOOT / 2) if bounded else np.sqrt(k * sig)
    assert moving.scale == pytest.approx(want, rel=1e-9), moving
    assert moving.evidence.get("motion_sigma_overshoot", False) is bounded
    assert fixed.scale == pytest.approx(np.sqrt(k * sig), rel=1e-9)  # a static camera: the geometric mean
    # σ within the bound of k: the geometric mean, however loose σ is
    monkeypatch.setattr(scale_motion, "fit_layout_and_offset",
                        lambda *a, **kw: {"sigma": 1.5, "se": 0.04 * 1.5, "delta_m": [0.0, 0.0, 0.0]})
    assert motion_scale(_res(k), J, P, K, _kp(J), None, moving=True).scale == pytest.approx(np.sqrt(k * 1.5))
