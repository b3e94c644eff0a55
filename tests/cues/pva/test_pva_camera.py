"""Issue 27: PVA-Net's camera stream, stabilised dynamics, uncertainty heads and fine-tuning (fast; tiny models)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from htd_refine.cues.features import CAM_FEAT_DIM

FPS = 30.0


def _cam_and_joints(T=60, shake=0.01, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(np.cumsum(rng.normal(0, shake, (T, 3)), 0)).as_matrix()
    t = np.cumsum(rng.normal(0, shake, (T, 3)), 0) + [0, 0, 4]
    jw = rng.normal(0, 0.3, (1, 17, 3)) + np.linspace(0, 1, T)[:, None, None] * np.array([1.0, 0, 0.5])
    jc = np.einsum("tij,tnj->tni", R, jw) + t[:, None]
    return R, t, jw, jc

def _parent(tmp_path):
    from htd_refine.cues.pva import PVANet, PVANetConfig, save_model

    torch.manual_seed(0)
    cfg = PVANetConfig(d_model=32, n_blocks=1, n_heads=1, kp_hidden=64, dyn_dim=32, dyn_heads=1, dyn_blocks=2,
                       init_feat_dim=13, dyn_base="init")
    m = PVANet(cfg)
    for p in m.parameters():  # a non-trivial parent (zero-initialised heads would hide a difference)
        p.data.add_(0.05 * torch.randn_like(p))
    m.eval()
    return save_model(tmp_path / "parent.pt", m, extra={"window": 32, "fps": FPS}), cfg

def _child(path, cfg, **kw):
    import dataclasses

    from htd_refine.cues.pva import PVANet
    from htd_refine.cues.train import init_from_parent

    m = PVANet(dataclasses.replace(cfg, **kw))
    init_from_parent(m, path)
    return m.eval()

def _batch(L=32, with_cam=True):
    g = torch.Generator().manual_seed(1)
    b = {"kp_feat": torch.randn(2, L, 17, 4, generator=g), "kp_conf": torch.rand(2, L, 17, generator=g),
         "init_feat": torch.randn(2, L, 17, 13, generator=g)}
    if with_cam:
        b["cam_feat"] = torch.randn(2, L, CAM_FEAT_DIM, generator=g)
    return b

def test_finetune_starts_exactly_at_the_parent(tmp_path):
    from htd_refine.cues.pva import load_model

    path, cfg = _parent(tmp_path)
    parent, _ = load_model(path)
    child = _child(path, cfg, cam_feat_dim=CAM_FEAT_DIM, dyn_frame="stabilised", uncertainty=True)
    with torch.no_grad():
        a, b = parent(_batch(with_cam=False)), child(_batch())
    assert torch.equal(a.vel, b.vel) and torch.equal(a.acc, b.acc) and torch.equal(a.kp2d, b.kp2d)
    assert a.vel_logstd is None and b.vel_logstd is not None and b.vel_logstd.shape == (2, 32, 17)
    with pytest.raises(ValueError, match="cam_feat"):
        child(_batch(with_cam=False))

def test_uncertainty_loss_never_moves_the_mean(tmp_path):
    from htd_refine.cues.pva import PVALossConfig, pva_losses

    path, cfg = _parent(tmp_path)
    child = _child(path, cfg, uncertainty=True).train()
    out = child(_batch(with_cam=False))
    tgt = {
        "vel": torch.randn(2, 32, 17, 3),
        "acc": torch.randn(2, 32, 17, 3),
        "valid": torch.ones(2, 32, dtype=torch.bool),
    }
    _, terms = pva_losses(out, tgt, PVALossConfig())
    child.zero_grad()
    (terms["L_Vu"] + terms["L_Au"]).backward()
    assert child.vel_head.unc[-1].weight.grad.abs().sum() > 0
    assert child.vel_head.mlp[-1].weight.grad is None or child.vel_head.mlp[-1].weight.grad.abs().sum() == 0
    assert child.encoder.mlp[0].weight.grad is None or child.encoder.mlp[0].weight.grad.abs().sum() == 0


def test_predict_with_the_camera_stream(tmp_path):
    """A camera-stream model needs the camera (clear error), gives conf in [0.05, 1] and, before any
    training (its new parts neutral), on a tripod exactly its parent's cues; the parent runs as before."""
    from htd_refine.core.errors import InputError
    from htd_refine.cues.predict import MIN_CUE_CONF, predict_from_keypoints
    from htd_refine.cues.pva import save_model

    path, cfg = _parent(tmp_path)
    child = _child(path, cfg, cam_feat_dim=CAM_FEAT_DIM, dyn_frame="stabilised", uncertainty=True)
    cpath = save_model(tmp_path / "child.pt", child, extra={"window": 32, "fps": FPS})
    T = 70
    R, t, _, jc = _cam_and_joints(T, shake=0.0)
    K = np.array([[1000.0, 0, 540], [0, 1000, 960], [0, 0, 1]])
    kp = np.einsum("ij,tnj->tni", K, jc / jc[..., 2:])[..., :2].astype(np.float32)
    a = predict_from_keypoints(kp, None, K, FPS, model_path=path, init_joints_cam=jc)
    assert a.vel_conf is None
    with pytest.raises(InputError, match="camera"):
        predict_from_keypoints(kp, None, K, FPS, model_path=cpath, init_joints_cam=jc)
    b = predict_from_keypoints(kp, None, K, FPS, model_path=cpath, init_joints_cam=jc, R_w2c=R, t_w2c=t)
    assert np.allclose(a.vel, b.vel, atol=1e-4) and np.allclose(a.acc, b.acc, atol=1e-3)
    assert b.vel_conf.shape == (T, 17) and b.vel_conf[1:].min() >= MIN_CUE_CONF and b.vel_conf.max() <= 1.0
    b.validate("test")
    # a moving camera: the camera's share is added back (stabilised model), at 25 fps too
    R, t, _, jc = _cam_and_joints(T, shake=0.02)
    c = predict_from_keypoints(kp, None, K, 25.0, model_path=cpath, init_joints_cam=jc, R_w2c=R, t_w2c=t)
    assert c.vel.shape == (T, 17, 3) and np.isfinite(c.vel).all() and np.isfinite(c.acc_conf).all()


def test_train_cli_finetunes_with_camera_regimes(tmp_path):
    """`train-pva --init-from PARENT --camera-stream --dyn-frame stabilised --uncertainty --camera-regimes ...` runs
    (2 steps, tiny synthetic mocap) and writes a model that predicts with vel_conf / acc_conf."""
    from htd_refine.bench.pva_data import FilmBank, WindowConfig
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.cues.train import TrainConfig, train

    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(60, FPS, np.random.default_rng(0)), fps=FPS)
    path, pcfg = _parent(tmp_path)
    wcfg = WindowConfig(
        window=32, regimes=(("handheld_strong", 1.0), ("pan", 1.0)), camera_stream=True, dyn_frame="stabilised"
    )
    bank = FilmBank([gt], 2, seed=1, cfg=wcfg, films=1, progress=False)
    b = bank.batch(0)
    assert b["cam_feat"].shape == (2, 32, CAM_FEAT_DIM)
    cfg = TrainConfig(
        steps=2,
        batch=2,
        window=32,
        width=32,
        blocks=1,
        heads=1,
        init_feat_dim=13,
        dyn_base="init",
        cam_feat_dim=CAM_FEAT_DIM,
        dyn_frame="stabilised",
        uncertainty=True,
        init_from=str(path),
    )
    res = train(bank, bank.windows(2, 9), cfg, tmp_path / "ft.pt", ckpt_every=1, progress=False)
    from htd_refine.cues.pva import load_model

    m, extra = load_model(res.model_path)
    assert m.config.cam_feat_dim == CAM_FEAT_DIM and m.config.uncertainty and extra["parent"]["path"] == str(path)
    assert "L_Vu" in extra["val_loss"] and len(extra["logstd_ref_vel"]) == 17


def test_predict_cues_takes_the_optimisers_camera_only_for_a_camera_aware_model(tmp_path):
    """``predict_cues(camera=...)``: a camera-aware model predicts in the given camera (the one E_V / E_A use
    after the camera policy), exactly as if the sequence carried it; a camera-frame model ignores it."""
    from htd_refine.conventions import CAMERA_FROM_ROOTS
    from htd_refine.cues.predict import predict_cues
    from htd_refine.cues.pva import save_model
    from htd_refine.optim.camera import policy_camera
    from tests.helpers.walks import shaky_walk

    path, cfg = _parent(tmp_path)
    child = _child(path, cfg, cam_feat_dim=CAM_FEAT_DIM, dyn_frame="stabilised", uncertainty=True)
    with torch.no_grad():  # a camera stream that does something
        for p in child.encoder.cam_mlp.parameters():
            p.add_(0.05 * torch.randn_like(p))
    cpath = save_model(tmp_path / "child.pt", child.eval(), extra={"window": 32, "fps": FPS})
    seq = shaky_walk(T=70, shake_deg=1.5, shake_m=0.02, meta={"camera": CAMERA_FROM_ROOTS})
    kp = np.einsum("tij,tnj->tni", seq.K, np.random.default_rng(0).normal(0, 0.2, (70, 17, 3)) + [0, 0, 4])
    seq = seq.replace(kp2d=(kp[..., :2] / kp[..., 2:]).astype(np.float32), kp2d_conf=np.ones((70, 17), np.float32))
    cam = policy_camera(seq, "auto")
    assert cam is not None and not np.allclose(cam[0], seq.R_w2c, atol=1e-4)  # smoothing moved it
    a = predict_cues(seq, cpath, camera=cam)
    b = predict_cues(seq.replace(R_w2c=cam[0].astype(np.float32), t_w2c=cam[1].astype(np.float32)), cpath)
    c = predict_cues(seq, cpath)
    assert np.allclose(a.vel, b.vel, atol=1e-5) and np.allclose(a.acc, b.acc, atol=1e-4)
    assert not np.allclose(a.acc, c.acc, atol=1e-2)  # the camera share differs with the camera
    p0, p1 = predict_cues(seq, path), predict_cues(seq, path, camera=cam)
    assert np.array_equal(p0.vel, p1.vel) and np.array_equal(p0.acc, p1.acc)
