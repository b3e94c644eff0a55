"""Simulated HMR errors: deterministic, the right ordering of jitter, exact frame maths."""
import numpy as np
import pytest
import torch

from htd_refine.bench import simulate as sim
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import FAMILY_REST_PELVIS
from htd_refine.metrics import jitter

BODY = SkeletonBody(family="smplx")


@pytest.fixture(scope="module")
def setup():
    gt = gt_from_params(BODY, *synthetic_walk_params(120, 30.0, np.random.default_rng(1)), 30.0)
    sc = make_scene("moving", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(1))
    return gt, sc


def _joints(seq):
    d = seq.torch()
    with torch.no_grad():
        return BODY(d["global_orient"], d["body_pose"], d["transl"]).joints.double().numpy()


def test_camera_world_round_trip(setup):
    gt, sc = setup
    J0 = np.asarray(FAMILY_REST_PELVIS["smplx"])
    go_c, tr_c = sim.to_camera_params(gt.global_orient, gt.transl, sc.R_w2c, sc.t_w2c, J0)
    go_w, tr_w = sim.to_world_params(go_c, tr_c, sc.R_w2c, sc.t_w2c, J0)
    assert np.allclose(tr_w, gt.transl, atol=1e-9)
    assert np.allclose(sim._R(go_w), sim._R(gt.global_orient), atol=1e-9)
    # camera-space params put the body where the world body lands in the camera
    jc = BODY(torch.tensor(go_c, dtype=torch.float32), torch.tensor(gt.body_pose, dtype=torch.float32),
              torch.tensor(tr_c, dtype=torch.float32)).joints.double().numpy()
    jw = np.einsum("tij,tnj->tni", sc.R_w2c, gt.joints) + sc.t_w2c[:, None]
    assert np.abs(jc - jw).max() < 1e-4


@pytest.mark.parametrize("name", ["tram", "tram_filter", "gvhmr", "human3r"])
def test_deterministic(setup, name):
    gt, sc = setup
    a = sim.simulate(gt, sc, sim.MODELS[name](), np.random.default_rng(5))
    b = sim.simulate(gt, sc, sim.MODELS[name](), np.random.default_rng(5))
    c = sim.simulate(gt, sc, sim.MODELS[name](), np.random.default_rng(6))
    for f in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert not np.allclose(a.transl, c.transl)
    assert a.family == gt.family and a.body_pose.shape == gt.body_pose.shape and a.num_frames == gt.num_frames


def test_jitter_ordering(setup):
    gt, sc = setup
    jit = {}
    for name in ("gvhmr", "tram", "tram_filter", "human3r"):
        vals = [
            jitter(_joints(sim.simulate(gt, sc, sim.MODELS[name](), np.random.default_rng(s))), gt.fps)
            for s in range(3)
        ]
        jit[name] = float(np.mean(vals))
    assert jit["human3r"] > 2 * jit["tram"] > 2 * jit["gvhmr"], jit
    assert jit["tram_filter"] < jit["tram"], jit


def test_zero_noise_reproduces_gt(setup):
    gt, sc = setup
    cam = sim.CameraEstimateErrors(scale_range=(1.0, 1.0), rot_drift_deg=0, rot_white_deg=0, trans_white_m=0)
    m = sim.CameraSpaceErrors(pose_white_deg=0, pose_bias_deg=0, orient_white_deg=0, orient_bias_deg=0, depth_white_m=0,
                              depth_bias_rel=0, lateral_white_m=0, camera=cam)
    seq = sim.simulate(gt, sc, m, np.random.default_rng(0))
    assert np.abs(_joints(seq) - gt.joints).max() < 1e-4
