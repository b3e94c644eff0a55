"""Floor evidence of the shape estimate (htd_refine.optim.shape_floor): planted-foot rays meeting y = 0 fix the
init's depth error, on a self-made walk whose feet stand on the floor."""
import numpy as np
import pytest
import torch

from htd_refine.conventions import SMPL_PARENTS
from htd_refine.optim.camera import FROM_ROOTS
from htd_refine.optim.shape import estimate_shape, shape_for_input
from htd_refine.optim.shape_floor import ray_depth_factor
from tests.helpers.shape_walk import floor_walk, too_far

T = 120


def _bones(body, betas):
    J = body.rest_joints(None if betas is None else torch.as_tensor(betas)).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


@pytest.fixture(scope="module")
def walk():
    """A slow walk of a subject with stature coefficient 1.7, its lower foot on y = 0 in every frame, filmed by a
    given camera (tests/helpers/shape_walk.py). Returns (true sequence with keypoints, body, betas)."""
    return floor_walk(T)


def _far(seq, body, factor):
    return too_far(seq, body, factor)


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


def test_a_floor_given_above_y0_is_where_the_rays_meet_it():
    """The whole scene 0.3 m higher (a world whose floor is y = 0.3, as `--ground y=0.3` says): with that floor the
    rays give the init's 5 % depth error; taken for y = 0 they do not."""
    seq, body, _ = floor_walk(T, floor_y=0.3)
    far = too_far(seq, body, 1.05, floor_y=0.3)
    right = ray_depth_factor(far, body, np.arange(T), floor_walk_betas(body), ground_y=0.3)
    wrong = ray_depth_factor(far, body, np.arange(T), floor_walk_betas(body))
    assert not right.reason and abs(right.factor / 1.05 - 1) < 0.005, right
    assert wrong.reason or abs(wrong.factor / 1.05 - 1) > 0.05, wrong
    est = estimate_shape(far, body, floor=True, floor_y=0.3)
    assert abs(est.depth_factor - 1.05) < 0.02, est.floor


def floor_walk_betas(body):
    b = torch.zeros(body.num_betas)
    b[0] = 1.7
    return b


def test_a_given_cameras_world_scale_is_not_taken_for_the_subjects_size(walk):
    """A SLAM-like world 1.2x too large (camera path and the body placed through it scaled about the first camera):
    with the HMR's camera-frame root in ``meta['incam']`` the estimate is the unscaled one; without it, the body
    placed 1.2x too far makes the subject look 1.2x larger."""
    from htd_refine.body.betas import rest_pelvis
    from htd_refine.core.geometry import world_to_incam
    from htd_refine.optim.scale import apply_scale

    seq, body, b_true = walk
    J0 = rest_pelvis(body, None)
    go_c, tr_c = world_to_incam(seq.global_orient.astype(np.float64), seq.transl.astype(np.float64),
                                seq.R_w2c.astype(np.float64), seq.t_w2c.astype(np.float64), J0)
    incam = {"global_orient": np.asarray(go_c, np.float32), "transl": np.asarray(tr_c, np.float32)}
    L = _bones(body, b_true)
    ref = estimate_shape(seq, body)
    big = apply_scale(seq.replace(meta={**seq.meta, "incam": incam}), J0, 1.2, "layout")
    est = estimate_shape(big, body)
    assert np.abs(_bones(body, est.betas) / L - 1).mean() < 0.02
    np.testing.assert_allclose(est.betas, ref.betas, atol=1e-3)
    bare = estimate_shape(big.replace(meta={k: v for k, v in big.meta.items() if k != "incam"}), body)
    assert bare.stature > est.stature + 0.08, (bare.stature, est.stature)  # 1.2 x 1.11, bounded to 1.2


def test_a_known_ground_brings_the_floor_evidence_for_a_given_camera(walk):
    """shape_for_input with a known ground and a given camera: an init 6 % too far is corrected and the line says
    so; 2 % too far moves by a small share at most (FloorRule: within ±1 %, never 0.5 points worse); 0.3 % too far is
    within the rays' own noise (the 2D estimate, bit for bit); a camera from the roots, or no ground, is the 2D
    estimate."""
    seq, body, b_true = walk
    L = _bones(body, b_true)
    gv = np.zeros(10, np.float32)  # coefficients of another model: the shape is estimated
    far = _far(seq, body, 1.06).replace(betas=gv)
    plain, _ = shape_for_input(far, body)
    out, msg = shape_for_input(far, body, ground=0.0)
    e_plain = np.abs(_bones(body, plain.betas) / L - 1).mean()
    e_floor = np.abs(_bones(body, out.betas) / L - 1).mean()
    # FloorRule takes a share of the rays' x1.048 (37 rays, ±1.6 %): x1.033, 2.6 % (round 5's dead band took all
    # of it: 1.4 %); within the 3 %, and the 2D estimate's 5.8 % more than halved
    assert e_floor < 0.03 and e_floor < e_plain / 2 and e_plain > 0.04, (e_floor, e_plain)
    assert "planted-foot rays meet the floor" in msg and msg.endswith("corrected"), msg
    assert 1.02 < out.meta["shape"]["depth_factor"] <= 1.06
    roots = far.replace(meta={**far.meta, "camera": FROM_ROOTS})
    np.testing.assert_array_equal(shape_for_input(roots, body, ground=0.0)[0].betas,
                                  shape_for_input(roots, body)[0].betas)
    assert "recovered from the roots" in shape_for_input(roots, body, ground=0.0)[0].meta["shape"]["floor"]
    near = _far(seq, body, 1.02).replace(betas=gv)
    part, msg = shape_for_input(near, body, ground=0.0)  # the rays (x0.988 here, ±2.1 %) move it by a small share
    assert abs(part.meta["shape"]["depth_factor"] - 1.0) < 0.01, msg
    e_part = np.abs(_bones(body, part.betas) / L - 1).mean()
    assert e_part < np.abs(_bones(body, shape_for_input(near, body)[0].betas) / L - 1).mean() + 0.005
    same = _far(seq, body, 1.003).replace(betas=gv)
    kept, msg = shape_for_input(same, body, ground=0.0)
    np.testing.assert_array_equal(kept.betas, shape_for_input(same, body)[0].betas)
    assert "within the rays' own noise" in kept.meta["shape"]["floor"] and "corrected" not in msg


@pytest.mark.parametrize("floor_y,camera_speed", [(0.0, 0.0), (0.3, 0.0), (0.0, 0.5)])
def test_an_exact_input_with_its_ground_given_stays_within_1_percent(floor_y, camera_speed):
    """refine --ground y=H's default: an exact init (true depth, given camera, static or trucking at 0.5 m/s, the
    floor where the feet stand) with coefficients of another model: the floor evidence finds nothing to correct and
    the bones stay within 1 %."""
    seq, body, b_true = floor_walk(T, floor_y=floor_y, camera_speed=camera_speed)
    L = _bones(body, b_true)
    out, msg = shape_for_input(seq.replace(betas=np.zeros(10, np.float32)), body, ground=floor_y)
    assert out.betas is not None and "planted-foot rays meet the floor" in out.meta["shape"]["floor"], msg
    assert abs(out.meta["shape"]["depth_factor"] - 1.0) < 0.01
    assert np.abs(_bones(body, out.betas) / L - 1).mean() < 0.01, msg


def test_the_floor_rule_weighs_the_rays_by_their_count_and_spread():
    """Round 6's FloorRule: a factor within the rays' own noise is not applied; few or scattered rays move the
    estimate less than many consistent ones; the share applied never exceeds the prior's (init vs systematic)."""
    from htd_refine.optim.shape_floor import FloorRule, RayDepth

    rule = FloorRule()
    many = RayDepth(factor=0.95, frames=200, log_mad=0.03)
    few = RayDepth(factor=0.95, frames=12, log_mad=0.03)
    scattered = RayDepth(factor=0.95, frames=200, log_mad=0.15)
    lk = {k: np.log(rule.applied(rd)) for k, rd in (("many", many), ("few", few), ("scattered", scattered))}
    assert np.log(0.95) < lk["many"] < lk["few"] < 0 and lk["many"] < lk["scattered"] < 0, lk
    assert abs(lk["many"]) < abs(np.log(0.95)), lk  # never beyond the rays' own factor
    assert rule.applied(RayDepth(factor=1.004, frames=200, log_mad=0.03)) == 1.0  # within its own noise
    assert rule.applied(RayDepth(factor=1.0, frames=5, log_mad=0.2)) == 1.0


def test_the_rays_factor_is_carried_to_every_frame_when_the_depth_error_drifts(walk):
    """Round 7 (seed 5's worst task): the init's depth error drifts, x1.00 at the clip's ends to x1.09 in its middle,
    and the feet's rays are seen only at the ends (the ankles unconfident in between, as a moving camera leaves the
    feet still in the image only there). The rays alone find the ends' error; carried by the 2D size factor's
    variation (``floor_transport``) they find the error over every frame, which is what the bone factors carry."""
    seq, body, b_true = walk
    k = 1.0 + 0.09 * np.sin(np.pi * np.arange(T) / (T - 1)) ** 2
    far = too_far(seq, body, k[:, None])
    conf = far.kp2d_conf.copy()
    conf[T // 4: 3 * T // 4, 15:17] = 0.1
    far = far.replace(kp2d_conf=conf)
    L = _bones(body, b_true)
    found, err = {}, {}
    for tr in (False, True):
        est = estimate_shape(far, body, floor=True, floor_transport=tr)
        found[tr], err[tr] = est.depth_factor, float(np.abs(_bones(body, est.betas) / L - 1).mean())
    truth = float(np.median(k))  # x1.044; the ends' x1.007, which the rays (posed with the estimate) see as x0.989
    gap = {tr: abs(found[tr] / truth - 1) for tr in found}
    assert gap[True] < 0.5 * gap[False] and gap[False] > 0.04, (found, truth)
    assert err[True] < err[False] - 0.015, err
    assert "carried from the rays' frames to all" in est.floor, est.floor


def test_a_planted_foot_is_found_under_a_moving_camera_by_its_floor_point():
    """Round 8: a camera trucking sideways at 0.5 m/s moves a planted foot in the image as fast as a swinging one, so
    the image test (``still="image"``) finds none of the planted frames; the floor point its ray meets, projected
    by the next frame's camera (``still="world"``), finds them whatever the camera's speed, and they measure the
    init's depth error as well. With a static camera the two tests are the same."""
    idx = np.arange(T)
    found = {}
    for speed in (0.0, 0.5):
        seq, body, b_true = floor_walk(T, camera_speed=speed)
        far = too_far(seq, body, 1.05, camera_speed=speed)
        for still in ("image", "world"):
            found[speed, still] = ray_depth_factor(far, body, idx, torch.as_tensor(b_true), still=still)
    assert found[0.0, "image"] == found[0.0, "world"], found
    assert found[0.5, "image"].frames < 0.5 * found[0.5, "world"].frames and found[0.5, "image"].reason, found
    assert found[0.5, "world"].frames >= 0.8 * found[0.0, "world"].frames, found
    assert abs(found[0.5, "world"].factor / 1.05 - 1) < 0.005, found[0.5, "world"]
    with pytest.raises(ValueError, match="still"):
        ray_depth_factor(far, body, idx, still="moving")
    # refine --ground y=H's default (optim.shape.FLOOR_STILL): the moving camera's init 6 % too far is corrected
    L = _bones(body, b_true)
    far = too_far(seq, body, 1.06, camera_speed=0.5).replace(betas=np.zeros(10, np.float32))
    out, msg = shape_for_input(far, body, ground=0.0)
    e_floor = np.abs(_bones(body, out.betas) / L - 1).mean()
    e_plain = np.abs(_bones(body, shape_for_input(far, body)[0].betas) / L - 1).mean()
    # both feet's rays (39, x1.037 ±1.9 %), x1.018 applied: 4.0 % against the 2D estimate's 5.8 % (the image test:
    # no rays, the 2D estimate)
    assert e_floor < e_plain - 0.015 and msg.endswith("corrected"), (e_floor, e_plain, msg)


def test_the_rays_detail_gives_each_rays_side_ankle_and_camera_height(walk):
    """benchmarks/shape_diagnose.py --bias (round 9): ``detail`` fills, ray by ray, the foot, the posed ankle height
    the ray meets the floor at (an exact init: the truth's) and the camera's height above the floor (the walk's 1.5 m),
    and leaves the rays as they are."""
    from htd_refine.optim.shape_floor import _planted_ray_factors

    seq, body, _ = walk
    idx = np.arange(T)
    det: dict = {}
    args = (seq, body, idx, None, 0.5, 0.25, 5.0, 0.0, "both", "world")
    f, down, rows = _planted_ray_factors(*args, detail=det)
    f0, _, rows0 = _planted_ray_factors(*args)
    np.testing.assert_array_equal(f, f0)
    np.testing.assert_array_equal(rows, rows0)
    assert f.size > 10 and all(det[k].shape == f.shape for k in ("side", "ankle_h", "camera_h"))
    assert set(np.unique(det["side"])) <= {0, 1} and np.allclose(det["camera_h"], 1.5)
    assert ((det["ankle_h"] > 0.03) & (det["ankle_h"] < 0.2)).all(), det["ankle_h"]
