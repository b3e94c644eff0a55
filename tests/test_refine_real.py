"""HTD-Refine on real GVHMR output with its ViTPose keypoints as the only cue (skips without ../shared)."""
import numpy as np
import pytest
import torch

from htd_refine.data import data_dir, missing_message

DEMO = data_dir() / "hmr_outputs" / "gvhmr_demo1" / "hmr4d_results.pt"
pytestmark = pytest.mark.skipif(not DEMO.is_file(), reason=missing_message("real GVHMR output gvhmr_demo1"))


def _reprojection_px(body, seq, conf_min=0.5):
    from htd_refine.body import pose_sequence
    from htd_refine.conventions import project, world_to_camera

    d = seq.torch(dtype=torch.float64)
    out = pose_sequence(body, seq)
    uv = project(world_to_camera(out.coco17.double(), d["R_w2c"], d["t_w2c"]), d["K"]).numpy()
    ok = seq.kp2d_conf > conf_min
    return float(np.linalg.norm(uv - seq.kp2d, axis=-1)[ok].mean())


def test_gvhmr_refine_with_keypoints_only_lowers_reprojection():
    from htd_refine.body import SkeletonBody
    from htd_refine.cues.cues import cues_from_sequence
    from htd_refine.io.readers import read_input
    from htd_refine.optim import RefineConfig, refine

    seq = read_input(DEMO)
    body = SkeletonBody(seq.family)
    before = _reprojection_px(body, seq)
    res = refine(seq, body, cues_from_sequence(seq), RefineConfig(iters=300, progress=False))
    out = res.sequence
    for name in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c"):
        assert np.isfinite(getattr(out, name)).all(), name
    after = _reprojection_px(body, out)
    assert after < before, (before, after)


def test_gvhmr_refine_with_pva_cues_lowers_jitter_and_keeps_reprojection():
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.cues.cues import cues_from_sequence
    from htd_refine.cues.predict import predict_cues
    from htd_refine.io.readers import read_input
    from htd_refine.metrics import jitter
    from htd_refine.optim import RefineConfig, refine

    seq = read_input(DEMO)
    body = SkeletonBody(seq.family)
    cfg = RefineConfig(iters=300, progress=False)
    with_pva = refine(seq, body, predict_cues(seq), cfg).sequence
    with_kp = refine(seq, body, cues_from_sequence(seq), cfg).sequence
    jit = lambda s: jitter(pose_sequence(body, s).joints.double().numpy(), fps=s.fps)  # noqa: E731
    assert jit(with_pva) < jit(seq)
    # "no worse than with the raw keypoints", up to 2 % (the velocity/acceleration terms
    # trade a fraction of a pixel for dynamics).
    assert _reprojection_px(body, with_pva) <= 1.02 * _reprojection_px(body, with_kp)
