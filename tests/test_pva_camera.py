"""Issue 27: camera regimes, PVA-Net's camera stream, stabilised dynamics and uncertainty (fast; no ../shared)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from htd_refine.bench.scenes import CAMERA_REGIMES, HELD_OUT_REGIMES, TRAIN_REGIMES, make_scene
from htd_refine.cues.features import (CAM_FEAT_DIM, camera_features, camera_induced_dynamics, init_features,
                                      stabilised_dynamics)

FPS = 30.0


def _walk(T=90):
    t = np.arange(T) / FPS
    pel = np.stack([0.8 * t, 0.95 + 0.02 * np.sin(6 * t), 0.3 * t], -1)
    pts = pel[:, None] + np.random.default_rng(0).normal(0, 0.3, (1, 17, 3))
    return pel, pts


def _angular_speed(R):
    dR = np.einsum("tij,tkj->tik", R[1:], R[:-1])
    return np.linalg.norm(Rotation.from_matrix(dR).as_rotvec(), axis=-1) * FPS


# ------------------------------------------------------------------------------- regimes
def test_historic_scenes_are_unchanged():
    """``static`` / ``moving`` (the default benchmark) give exactly the cameras of before issue 27
    (fingerprint taken with the scenes module of commit e2d4365 on this input and seed)."""
    pel, pts = _walk()
    s = make_scene("static", pel, pts, FPS, np.random.default_rng(11))
    m = make_scene("moving", pel, pts, FPS, np.random.default_rng(11))
    assert (s.kind, m.kind) == ("static", "moving")
    assert float(s.R_w2c.sum()) == pytest.approx(4.323030382956672, abs=1e-12)
    assert float(s.t_w2c.sum()) == pytest.approx(468.0086957121813, abs=1e-10)
    assert float(m.R_w2c.sum()) == pytest.approx(-94.82569423497435, abs=1e-12)
    assert float(m.t_w2c.sum()) == pytest.approx(332.3477900661493, abs=1e-10)


def test_regimes_are_deterministic_visible_and_ordered_by_shake():
    pel, pts = _walk()
    assert set(TRAIN_REGIMES) & set(HELD_OUT_REGIMES) == set()
    from htd_refine.bench.scenes import in_view_fraction

    speed = {}
    for r in CAMERA_REGIMES:
        a = make_scene(r, pel, pts, FPS, np.random.default_rng(3))
        b = make_scene(r, pel, pts, FPS, np.random.default_rng(3))
        assert a.kind == r and np.array_equal(a.R_w2c, b.R_w2c) and np.array_equal(a.t_w2c, b.t_w2c)
        assert in_view_fraction(pts, a) >= 0.85, r
        R = a.R_w2c
        assert np.allclose(np.einsum("tij,tkj->tik", R, R), np.eye(3), atol=1e-9)
        # high-frequency angular speed (shake): second difference of the rotation vectors about the mean
        speed[r] = float(np.median([np.median(_angular_speed(make_scene(r, pel, pts, FPS, np.random.default_rng(k)).R_w2c))
                                    for k in range(4)]))
    assert speed["tripod"] == 0.0
    assert speed["handheld_strong"] > speed["handheld_gentle"] > 0
    with pytest.raises(ValueError, match="unknown scene kind"):
        make_scene("shaky", pel, pts, FPS, np.random.default_rng(0))


# ------------------------------------------------------------------------------- features
def _cam_and_joints(T=60, shake=0.01, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(np.cumsum(rng.normal(0, shake, (T, 3)), 0)).as_matrix()
    t = np.cumsum(rng.normal(0, shake, (T, 3)), 0) + [0, 0, 4]
    jw = rng.normal(0, 0.3, (1, 17, 3)) + np.linspace(0, 1, T)[:, None, None] * np.array([1.0, 0, 0.5])
    jc = np.einsum("tij,tnj->tni", R, jw) + t[:, None]
    return R, t, jw, jc


def test_stabilised_plus_camera_share_is_the_camera_space_difference():
    R, t, jw, jc = _cam_and_joints()
    vs, as_ = stabilised_dynamics(jc, R, t, FPS)
    vi, ai = camera_induced_dynamics(jc, R, t, FPS)
    assert np.allclose(vs[1:] + vi[1:], np.diff(jc, axis=0) * FPS, atol=1e-9)
    assert np.allclose(as_[1:-1] + ai[1:-1], (jc[2:] - 2 * jc[1:-1] + jc[:-2]) * FPS ** 2, atol=1e-6)
    # the stabilised velocity is the world velocity in camera t's orientation: the shake is gone
    v_world = np.diff(jw, axis=0) * FPS
    assert np.allclose(vs[1:], np.einsum("tij,tnj->tni", R[1:], v_world), atol=1e-9)
    # only relative camera motion matters: a rigid change of the world frame changes nothing
    G = Rotation.from_rotvec([0.3, -1.0, 0.2]).as_matrix()
    R2 = np.einsum("tij,jk->tik", R, G.T)  # world' = G world
    assert np.allclose(stabilised_dynamics(jc, R2, t, FPS)[0][1:], vs[1:], atol=1e-9)


def test_camera_features_of_a_tripod_are_zero_and_the_base_is_unchanged():
    R, t, _, jc = _cam_and_joints(shake=0.0)
    f = camera_features(R, t, jc, FPS)
    assert f.shape == (len(R), CAM_FEAT_DIM) and np.abs(f).max() < 1e-6
    assert np.allclose(init_features(jc, FPS, R, t), init_features(jc, FPS), atol=1e-5)
    R, t, _, jc = _cam_and_joints(shake=0.02)
    f = camera_features(R, t, jc, FPS)
    assert np.abs(f[:, :3]).max() > 0.1  # rad/s of a shaking camera


# ------------------------------------------------------------------------------- model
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
    tgt = {"vel": torch.randn(2, 32, 17, 3), "acc": torch.randn(2, 32, 17, 3), "valid": torch.ones(2, 32, dtype=torch.bool)}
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
    from htd_refine.cues.pva import save_model
    from htd_refine.cues.predict import MIN_CUE_CONF, predict_from_keypoints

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
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.bench.pva_data import FilmBank, WindowConfig
    from htd_refine.cues.train import TrainConfig, train

    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(60, FPS, np.random.default_rng(0)), fps=FPS)
    path, pcfg = _parent(tmp_path)
    wcfg = WindowConfig(window=32, regimes=(("handheld_strong", 1.0), ("pan", 1.0)), camera_stream=True, dyn_frame="stabilised")
    bank = FilmBank([gt], 2, seed=1, cfg=wcfg, films=1, progress=False)
    b = bank.batch(0)
    assert b["cam_feat"].shape == (2, 32, CAM_FEAT_DIM)
    cfg = TrainConfig(steps=2, batch=2, window=32, width=32, blocks=1, heads=1, init_feat_dim=13, dyn_base="init",
                      cam_feat_dim=CAM_FEAT_DIM, dyn_frame="stabilised", uncertainty=True, init_from=str(path))
    res = train(bank, bank.windows(2, 9), cfg, tmp_path / "ft.pt", ckpt_every=1, progress=False)
    from htd_refine.cues.pva import load_model

    m, extra = load_model(res.model_path)
    assert m.config.cam_feat_dim == CAM_FEAT_DIM and m.config.uncertainty and extra["parent"]["path"] == str(path)
    assert "L_Vu" in extra["val_loss"] and len(extra["logstd_ref_vel"]) == 17


def test_bench_unknown_camera_regime_is_a_clear_error(tmp_path, capsys):
    from htd_refine.cli import main

    assert main(["bench", "--mocap", str(tmp_path), "--camera-regime", "shaky", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "shaky" in err and "orbit" in err and "Traceback" not in err
