"""bench.init_variants: simulated inits at other noise levels (issue 27's held-out checks; fast, synthetic)."""
import numpy as np
import pytest
import torch

from htd_refine.bench import init_variants as iv
from htd_refine.bench import simulate as sim
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import jitter

BODY = SkeletonBody(family="smplx")


def test_parse_and_scale_only_the_per_frame_errors():
    assert iv.parse_variant("gvhmr") == ("gvhmr", 1.0) and iv.parse_variant("tram*0.7") == ("tram", 0.7)
    for bad in ("tram*x", "tram*0", "tram*-1"):
        with pytest.raises(ValueError, match="factor"):
            iv.parse_variant(bad)
    base = sim.tram_like()
    v = iv.scaled_white(base, 1.5)
    assert v.pose_white_deg == pytest.approx(1.5 * base.pose_white_deg)
    assert v.depth_white_m == pytest.approx(1.5 * base.depth_white_m)
    assert v.camera.rot_white_deg == pytest.approx(1.5 * base.camera.rot_white_deg)
    assert (v.pose_bias_deg, v.depth_bias_rel, v.camera.rot_drift_deg) == (
        base.pose_bias_deg, base.depth_bias_rel, base.camera.rot_drift_deg)  # slow errors untouched
    assert v.name == "tram_like*1.5"
    with pytest.raises(ValueError, match="unknown preset"):
        iv.register_init_variants(["nope*2"])


def _joints(seq):
    d = seq.torch()
    with torch.no_grad():
        return BODY(d["global_orient"], d["body_pose"], d["transl"]).joints.double().numpy()


def test_a_registered_variant_is_its_parents_draw_scaled():
    from htd_refine.bench import runner, task

    names = iv.register_init_variants(["tram", "tram*1", "tram*2"])
    assert names == ["tram", "tram*1", "tram*2"] and "tram*2" in runner.INITS
    runner.BenchConfig(inits=("tram*2", "gvhmr"), cues="sim").validate()
    gt = gt_from_params(BODY, *synthetic_walk_params(90, 30.0, np.random.default_rng(1)), 30.0)
    scene = make_scene("static", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(1))
    seqs = {n: task.simulate_init(gt, scene, n, 0, 0, BODY, "exact") for n in names}
    assert np.array_equal(seqs["tram"].body_pose, seqs["tram*1"].body_pose)  # the same stream
    j1, j2 = jitter(_joints(seqs["tram"]), 30.0), jitter(_joints(seqs["tram*2"]), 30.0)
    assert j2 > 1.5 * j1  # twice the per-frame noise: clearly rougher
