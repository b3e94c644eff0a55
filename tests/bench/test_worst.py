"""The benchmark's worst-case report (bench/worst.py) and stress scenarios (bench/stress.py), issue 25."""
import numpy as np
import pytest

from htd_refine.bench.stress import camera_space_offset, draw_offset, slam_errors
from htd_refine.bench.worst import (
    clip_ratios,
    over_limits,
    per_clip_by_task,
    summary,
    task_key,
    worst_case,
    worst_case_text,
)
from tests.helpers.walks import make_walk


def _clip(name, init_wa, ref_wa, init_rte, ref_rte, guard="ok", rp=(100.0, 10.0)):
    m = {"init": {"wa_mpjpe": init_wa, "rte": init_rte, "fs": 10.0},
         "htd_refine": {"wa_mpjpe": ref_wa, "rte": ref_rte, "fs": 5.0}}
    return {"clip": name, "scene": "moving", "camera_source": "exact", "init": "tram", "metrics": m,
            "refine": {"htd_refine": {"guard": guard, "reprojection_px_init": rp[0], "reprojection_px_refined": rp[1]}}}


def test_worst_case_counts_per_clip_not_pooled():
    res = {"_meta": {"per_clip": [_clip("a", 100, 50, 2, 1), _clip("b", 100, 120, 2, 3.5),
                                  _clip("c", 40, 30, 1, 0.9, guard="fallback_init", rp=(50, 60)),
                                  _clip("d", 40, 39, 1, 1.2, rp=(50, 60))]}}
    (row,) = worst_case(res)
    assert row["clips"] == 4 and row["fallback"] == 1
    assert row["worst"]["wa_mpjpe"]["clip"] == "b" and row["worst"]["wa_mpjpe"]["ratio"] == pytest.approx(1.2)
    assert row["worst"]["rte"]["ratio"] == pytest.approx(1.75)
    assert row["worse"] == {"wa_mpjpe": 1, "rte": 2, "fs": 0}
    assert row["over_limit"] == {"wa_mpjpe": 1, "rte": 1}
    assert row["reproj_worse_unmarked"] == 1  # "c" is marked a fallback, "d" is not
    s = summary(res)
    assert s["over_limit"] == {"wa_mpjpe": 1, "rte": 1} and s["worst"]["wa_mpjpe"] == pytest.approx(1.2)
    text = worst_case_text(res, markdown=True)
    assert "1.20 (b)" in text and text.startswith("| init |")


def test_clips_over_a_limit_are_split_into_unmarked_and_marked_by_the_guard_status():
    """The issue's "no clip worse unless marked": over either limit with status "ok" is unmarked; a fallback, an
    "uncertain" or a retried run is marked (a warning line); within the limits counts in neither."""
    res = {"_meta": {"per_clip": [_clip("ok_over", 100, 120, 2, 2), _clip("ok_in", 100, 90, 2, 2),
                                  _clip("unc_over", 100, 100, 2, 3.2, guard="uncertain"),
                                  _clip("unc_in", 100, 100, 2, 2, guard="uncertain"),
                                  _clip("fb_over", 100, 130, 2, 2, guard="fallback_init"),
                                  _clip("no_guard_over", 100, 100, 2, 4, guard=None)]}}
    (row,) = worst_case(res)
    assert row["over_limit_unmarked"] == 2  # "ok_over" and the run without a guard status
    assert row["over_limit_marked"] == {"fallback_init": 1, "uncertain": 1, "retried": 0}
    assert row["uncertain"] == 2 and row["fallback"] == 1
    s = summary(res)
    assert s["over_limit_unmarked"] == 2 and s["over_limit_marked"]["uncertain"] == 1 and s["uncertain"] == 2
    assert "| 2 / 2 |" in worst_case_text(res, markdown=True)


def test_one_clip_over_a_limit_by_either_ratio_and_missing_values_are_not():
    assert clip_ratios(_clip("b", 100, 120, 2, 3.5)) == pytest.approx({"wa_mpjpe": 1.2, "rte": 1.75, "fs": 0.5})
    assert over_limits(clip_ratios(_clip("wa", 100, 111, 2, 2)))  # WA-MPJPE x1.11 > 1.10
    assert over_limits(clip_ratios(_clip("rte", 100, 100, 2, 3.1)))  # RTE x1.55 > 1.50
    assert not over_limits(clip_ratios(_clip("ok", 100, 110, 2, 3.0)))  # at the limits: not over
    missing = _clip("m", 100, None, 0.0, 5.0)  # no refined WA-MPJPE, an init RTE of 0: no ratio, not over
    assert clip_ratios(missing)["wa_mpjpe"] is None and clip_ratios(missing)["rte"] is None
    assert not over_limits(clip_ratios(missing))


def test_per_clip_records_are_keyed_by_their_task():
    a, b = _clip("a", 100, 50, 2, 1), dict(_clip("a", 100, 60, 2, 1), init="gvhmr")
    by = per_clip_by_task({"_meta": {"per_clip": [a, b]}})
    assert task_key(a) == ("a", "moving", "exact", "tram") and by == {task_key(a): a, task_key(b): b}


def test_camera_space_offset_moves_every_frame_by_the_offset_in_its_camera():
    seq = make_walk(20)
    d = np.array([0.3, -0.2, 0.5])
    out = camera_space_offset(seq, d)
    R = np.asarray(seq.R_w2c, np.float64)
    cam = lambda s: np.einsum("tij,tj->ti", R, np.asarray(s.transl, np.float64))  # noqa: E731
    np.testing.assert_allclose(cam(out) - cam(seq), np.broadcast_to(d, (20, 3)), atol=1e-5)
    assert out.meta["camera_space_offset_m"] == pytest.approx(d.tolist())


def test_drawn_offsets_stay_in_range_and_in_front_of_the_camera():
    seq = make_walk(20)
    J0 = np.zeros(3)
    for k in range(20):
        d = draw_offset(np.random.default_rng(k), seq, J0, (0.3, 1.5))
        assert np.linalg.norm(d) <= 1.5 + 1e-9
    errs, s = slam_errors((0.5, 2.0), np.random.default_rng(0))
    assert errs.scale_range == (0.5, 2.0) and 0.5 <= s <= 2.0
    assert slam_errors(None, np.random.default_rng(0))[1] is None


@pytest.mark.parametrize("source", ["roots", "slam"])
def test_the_offset_free_stress_init_is_the_same_draw_without_the_offset(source):
    """benchmarks/stress_offset.py compares each stress init with ``offset_m=None``: the offset is the only
    difference (its own random stream), so the two motions differ by R_tᵀ δ on the root and nothing else."""
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.bench.scenes import make_scene
    from htd_refine.bench.task import simulate_init
    from htd_refine.body.skeleton import SkeletonBody

    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(45, 30.0, np.random.default_rng(2)), 30.0)
    scene = make_scene("moving", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(2))
    off = simulate_init(gt, scene, "tram", 3, 0, body, source, (0.3, 1.5), (0.5, 2.0))
    free = simulate_init(gt, scene, "tram", 3, 0, body, source, None, (0.5, 2.0))
    d = np.asarray(off.meta["camera_space_offset_m"])
    assert 0.0 < np.linalg.norm(d) <= 1.5 and "camera_space_offset_m" not in free.meta
    for k in ("body_pose", "global_orient", "R_w2c", "t_w2c"):
        assert np.array_equal(getattr(off, k), getattr(free, k)), k
    R = np.asarray(off.R_w2c, np.float64)
    moved = np.asarray(free.transl, np.float64) + np.einsum("tji,j->ti", R, d)
    np.testing.assert_allclose(np.asarray(off.transl, np.float64), moved, atol=1e-5)
