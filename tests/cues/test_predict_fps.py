"""PVA-Net cues at any frame rate: the same motion at 30 and 60 fps gives the same physical cues."""
from __future__ import annotations

import numpy as np
import pytest

from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.cues.predict import _resample, predict_from_keypoints, shipped_model_path


def _project(coco_w, sc):
    pc = np.einsum("tij,tnj->tni", sc.R_w2c, coco_w) + sc.t_w2c[:, None]
    return np.einsum("tij,tnj->tni", sc.K, pc / pc[..., 2:3])[..., :2].astype(np.float32), pc


@pytest.fixture(scope="module")
def walk60():
    if not shipped_model_path().exists():
        pytest.skip("no shipped PVA-Net model")
    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(240, 60.0, np.random.default_rng(2)), fps=60.0)
    sc = make_scene("static", 0.5 * (gt.coco17[:, 11] + gt.coco17[:, 12]), gt.coco17, 60.0, np.random.default_rng(2))
    return gt, sc


def _cues(gt, sc, step):
    """Cues of every ``step``-th frame (60 / step fps): noise-free detections, the true camera-space joints as init."""
    sub = _Sub(sc, step)
    kp, pc = _project(gt.coco17[::step], sub)
    T = kp.shape[0]
    c = predict_from_keypoints(kp, np.full((T, 17), 0.9, np.float32), sub.K, 60.0 / step, init_joints_cam=pc)
    return c, pc


class _Sub:  # every ``step``-th frame of a scene (only what _project reads)
    def __init__(self, sc, step):
        self.R_w2c, self.t_w2c = sc.R_w2c[::step], sc.t_w2c[::step]
        self.K = sc.K[::step] if sc.K.ndim == 3 else np.broadcast_to(sc.K, (len(self.R_w2c), 3, 3))


def test_same_motion_at_30_and_60_fps(walk60):
    gt, sc = walk60
    c30, pc30 = _cues(gt, sc, 2)
    c60, pc60 = _cues(gt, sc, 1)
    assert c60.meta["resampled"] and not c30.meta["resampled"]
    assert c60.vel.shape == (240, 17, 3) and c30.vel.shape == (120, 17, 3)
    inner30, inner60 = slice(4, -4), slice(8, -8)
    v30 = np.linalg.norm(c30.vel[inner30], axis=-1).mean()
    v60 = np.linalg.norm(c60.vel[inner60], axis=-1).mean()
    a30 = np.linalg.norm(c30.acc[inner30], axis=-1).mean()
    a60 = np.linalg.norm(c60.acc[inner60], axis=-1).mean()
    assert abs(v60 / v30 - 1) < 0.10, (v30, v60)
    assert abs(a60 / a30 - 1) < 0.20, (a30, a60)
    # the cues are physical rates, not per-frame differences: the network's speed is the motion's
    gt_v = np.linalg.norm(np.diff(pc30, axis=0) * 30.0, axis=-1)[inner30].mean()
    assert 0.5 < v30 / gt_v < 1.5, (v30, gt_v)
    # frame by frame, the 60-fps cue sampled at the 30-fps frames follows the 30-fps cue
    v60_at30 = _resample(c60.vel.astype(np.float64), (np.arange(240) - 0.5) / 60, (np.arange(120) - 0.5) / 30)
    err = np.linalg.norm(v60_at30 - c30.vel, axis=-1)[inner30].mean()
    assert err < 0.25 * v30, (err, v30)


def test_resample_roundtrip_is_exact_on_lines():
    t_src = np.arange(10) / 30.0
    x = 3.0 * t_src[:, None] + 1.0
    t_dst = np.arange(19) / 60.0
    np.testing.assert_allclose(_resample(x, t_src, t_dst), 3.0 * t_dst[:, None] + 1.0, atol=1e-12)


@pytest.mark.parametrize("T", [250, 40])  # 250: 7 windows of 64 (two batches of WINDOW_BATCH=4); 40: one short
def test_windows_batched_equal_windows_run_one_by_one(monkeypatch, T):
    """run_model sends equal-length windows through the network in batches (speed, issue 22); the blended
    cues equal those of one window per forward to float32 rounding."""
    import htd_refine.cues.windows as P
    from htd_refine.cues.pva.checkpoint import load_model

    model, _ = load_model(shipped_model_path(), map_location="cpu")
    rng = np.random.default_rng(0)
    kp_feat = rng.normal(size=(T, 17, 4)).astype(np.float32)
    kp_conf = rng.uniform(0.5, 1.0, size=(T, 17)).astype(np.float32)
    d = model.config.init_feat_dim
    init = rng.normal(size=(T, 17, d)).astype(np.float32) if d else None
    monkeypatch.setattr(P, "WINDOW_BATCH", 4)
    batched = P.run_model(model, kp_feat, kp_conf, 64, init_feat=init)
    monkeypatch.setattr(P, "WINDOW_BATCH", 1)
    single = P.run_model(model, kp_feat, kp_conf, 64, init_feat=init)
    for a, b in zip(batched, single):
        assert a.shape == b.shape and np.isfinite(a).all()
        assert np.abs(a - b).max() <= 1e-5 * max(1.0, np.abs(b).max())
