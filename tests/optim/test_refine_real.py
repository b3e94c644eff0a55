"""HTD-Refine on real GVHMR output with its ViTPose keypoints as the only cue (skips without ../shared)."""
import numpy as np
import pytest
import torch

from htd_refine.data import data_dir
from tests.helpers.data_skips import needs

DEMO = data_dir() / "hmr_outputs" / "gvhmr_demo1" / "hmr4d_results.pt"
pytestmark = pytest.mark.skipif(not DEMO.is_file(), reason=needs("hmr_outputs/gvhmr_demo1/hmr4d_results.pt",
                                                                             what="the real GVHMR output"))


def _reprojection_px(body, seq, conf_min=0.5):
    from htd_refine.body import pose_sequence
    from htd_refine.conventions import project, world_to_camera

    d = seq.torch(dtype=torch.float64)
    out = pose_sequence(body, seq)
    uv = project(world_to_camera(out.coco17.double(), d["R_w2c"], d["t_w2c"]), d["K"]).numpy()
    ok = seq.kp2d_conf > conf_min
    return float(np.linalg.norm(uv - seq.kp2d, axis=-1)[ok].mean())


def _keypoints_only_lowers_reprojection():
    from htd_refine.body import SkeletonBody
    from htd_refine.cues.cues import cues_from_sequence
    from htd_refine.io.readers import read_input
    from htd_refine.optim import RefineConfig, SolverConfig, refine

    seq = read_input(DEMO)
    body = SkeletonBody(seq.family)
    before = _reprojection_px(body, seq)
    res = refine(seq, body, cues_from_sequence(seq), RefineConfig(solver=SolverConfig(iters=300), progress=False))
    out = res.sequence
    for name in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c"):
        assert np.isfinite(getattr(out, name)).all(), name
    after = _reprojection_px(body, out)
    assert after < before, (before, after)


def _pva_cues_lower_jitter_and_keep_reprojection():
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.cues.cues import cues_from_sequence
    from htd_refine.cues.predict import predict_cues
    from htd_refine.io.readers import read_input
    from htd_refine.metrics import jitter
    from htd_refine.optim import RefineConfig, SolverConfig, refine

    seq = read_input(DEMO)
    body = SkeletonBody(seq.family)
    cfg = RefineConfig(solver=SolverConfig(iters=300), progress=False)
    with_pva = refine(seq, body, predict_cues(seq), cfg).sequence
    with_kp = refine(seq, body, cues_from_sequence(seq), cfg).sequence
    jit = lambda s: jitter(pose_sequence(body, s).joints.double().numpy(), fps=s.fps)  # noqa: E731
    assert jit(with_pva) < jit(seq)
    # "no worse than with the raw keypoints", up to 2 % (the velocity/acceleration terms
    # trade a fraction of a pixel for dynamics).
    assert _reprojection_px(body, with_pva) <= 1.02 * _reprojection_px(body, with_kp)


def _read_refine_write_keeps_layout_and_bvh_round_trips(tmp_path):
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.cues.cues import cues_from_sequence
    from htd_refine.io.readers import read_input
    from htd_refine.io.writers import export_bvh, read_smpl_bvh, write_gvhmr
    from htd_refine.optim import RefineConfig, SolverConfig, refine

    seq = read_input(DEMO)
    body = SkeletonBody(seq.family)
    cfg = RefineConfig(solver=SolverConfig(iters=100), progress=False)
    refined = refine(seq, body, cues_from_sequence(seq), cfg).sequence
    out = write_gvhmr(tmp_path / "hmr4d_results.pt", refined, DEMO)
    orig = torch.load(DEMO, weights_only=True, map_location="cpu")
    new = torch.load(out, weights_only=True, map_location="cpu")
    assert set(new) == set(orig)
    for k, v in orig["smpl_params_global"].items():
        assert new["smpl_params_global"][k].shape == v.shape and new["smpl_params_global"][k].dtype == v.dtype, k
    assert not torch.allclose(new["smpl_params_global"]["transl"], orig["smpl_params_global"]["transl"])

    bvh = export_bvh(tmp_path / "out.bvh", refined, body=body)
    go, bp, tr, fps = read_smpl_bvh(bvh, body=body, family=seq.family)
    back = refined.replace(global_orient=np.asarray(go, np.float32), body_pose=np.asarray(bp, np.float32),
                           transl=np.asarray(tr, np.float32))
    a, b = pose_sequence(body, refined).joints, pose_sequence(body, back).joints
    assert float((a - b).norm(dim=-1).max()) < 1e-3 and fps == refined.fps


def test_gvhmr_real_refine():
    """On real GVHMR output: keypoints alone lower the reprojection; PVA-Net cues lower jitter at the same
    reprojection; read -> refine -> write keeps GVHMR's layout and BVH round-trips."""
    import tempfile
    from pathlib import Path

    _keypoints_only_lowers_reprojection()
    _pva_cues_lower_jitter_and_keep_reprojection()
    with tempfile.TemporaryDirectory() as d:
        _read_refine_write_keeps_layout_and_bvh_round_trips(Path(d))
