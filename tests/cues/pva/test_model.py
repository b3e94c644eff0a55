"""Tests for the PVA-Net network (htd_refine.cues.pva)."""

from __future__ import annotations

import math

import pytest
import torch

from htd_refine.cues.pva import (
    PVALossConfig,
    PVANet,
    PVANetConfig,
    RotaryEmbedding,
    TargetStats,
    TemporalTransformer,
    ViTPoseEncoder,
    VitPoseLoadError,
    argmax_decode,
    count_parameters,
    heatmap_to_norm,
    keypoints_to_pixels,
    load_model,
    load_vitpose_hf,
    make_keypoint_features,
    make_optimizer,
    norm_to_heatmap,
    pva_losses,
    render_gaussian_heatmaps,
    save_model,
    soft_argmax_decode,
    step_lr_factor,
    train_step,
)
from htd_refine.cues.pva.model import PVAOutput

J = 17


def _small_kp_cfg(**kw) -> PVANetConfig:
    base = dict(d_model=32, n_blocks=2, n_heads=2, kp_hidden=64, dyn_dim=32, dyn_heads=2, dropout=0.0)
    base.update(kw)
    return PVANetConfig(**base)


def _tiny_img_cfg(**kw) -> PVANetConfig:
    base = dict(image_size=(64, 48), n_blocks=2, n_heads=2, dyn_dim=32, dyn_heads=2, deconv_channels=32, dropout=0.0)
    base.update(kw)
    return PVANetConfig.vitpose("tiny", **base)


def _toy_kp_batch(B: int = 2, L: int = 32, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(L, dtype=torch.float32)
    phase = torch.rand(B, 1, J, 1, generator=g) * 6.28
    kp = 0.2 * torch.sin(0.2 * t[None, :, None, None] + phase).expand(B, L, J, 2).clone()
    kp[..., 1] = kp[..., 1] * 0.5
    feat = torch.cat((kp + 0.01 * torch.randn(B, L, J, 2, generator=g), kp * 0.5), dim=-1)
    conf = torch.rand(B, L, J, generator=g) * 0.5 + 0.5
    # learnable toy dynamics: finite differences of the keypoint track (depth fixed)
    pos = torch.cat((kp, torch.zeros(B, L, J, 1)), dim=-1) * 10.0
    vel = torch.full((B, L, J, 3), float("nan"))
    vel[:, 1:] = pos[:, 1:] - pos[:, :-1]
    acc = torch.full((B, L, J, 3), float("nan"))
    acc[:, 1:-1] = (pos[:, 2:] - 2 * pos[:, 1:-1] + pos[:, :-2]) * 10.0
    return {"kp_feat": feat, "kp_conf": conf, "valid": torch.ones(B, L, dtype=torch.bool),
            "kp2d": kp, "kp2d_weight": conf, "vel": vel, "acc": acc}


# ------------------------------------------------------------------------------ RoPE
def test_rope_relative_position_property() -> None:
    torch.manual_seed(0)
    rope = RotaryEmbedding(16)
    q = torch.randn(1, 1, 1, 16)
    k = torch.randn(1, 1, 1, 16)

    def score(pq: float, pk: float) -> float:
        qr, _ = rope(q, q, torch.tensor([pq]))
        _, kr = rope(k, k, torch.tensor([pk]))
        return float((qr * kr).sum())

    for off in (0.0, 1.0, 5.0, -3.0):
        ref = score(10.0 + off, 10.0)
        for base in (0.0, 3.0, 97.0, 500.0):
            assert score(base + off, base) == pytest.approx(ref, abs=1e-4)
    assert score(0.0, 0.0) == pytest.approx(float((q * k).sum()), abs=1e-5)  # no rotation at 0
    # rotation preserves norms
    qr, kr = rope(q.expand(1, 1, 7, 16), k.expand(1, 1, 7, 16))
    assert torch.allclose(qr.norm(dim=-1), q.norm(dim=-1).expand(1, 1, 7), atol=1e-5)


def test_rope_any_length_and_batched_positions() -> None:
    rope = RotaryEmbedding(8)
    q = torch.randn(2, 3, 50, 8)
    a, _ = rope(q, q)
    b, _ = rope(q, q, torch.arange(50).expand(2, 50))
    assert torch.allclose(a, b, atol=1e-6)
    with pytest.raises(ValueError):
        RotaryEmbedding(7)


# ------------------------------------------------------------------------------ transformer
def test_transformer_shapes_and_mask() -> None:
    torch.manual_seed(0)
    tr = TemporalTransformer(32, depth=2, n_heads=4).eval()
    x = torch.randn(2, 20, 32)
    assert tr(x).shape == (2, 20, 32)
    valid = torch.ones(2, 20, dtype=torch.bool)
    valid[1, 12:] = False
    y = tr(x, valid)
    # valid frames of the padded sample equal the unpadded (truncated) run
    y_trunc = tr(x[1:, :12])
    assert torch.allclose(y[1, :12], y_trunc[0], atol=1e-5)
    # padded content does not influence valid outputs
    x2 = x.clone()
    x2[1, 12:] = 1e3 * torch.randn(8, 32)
    assert torch.allclose(tr(x2, valid)[1, :12], y[1, :12], atol=1e-5)
    # fully padded sample yields finite numbers
    valid[0] = False
    assert torch.isfinite(tr(x, valid)).all()


# ------------------------------------------------------------------------------ keypoint model
def test_keypoint_pvanet_shapes() -> None:
    model = PVANet(PVANetConfig())  # the default config
    assert count_parameters(model) < 10_000_000
    b = _toy_kp_batch(2, 32)
    out = model(b)
    assert out.kp2d.shape == (2, 32, J, 2)
    assert out.vel.shape == (2, 32, J, 3) and out.acc.shape == (2, 32, J, 3)
    assert out.heatmaps is None
    assert all(torch.isfinite(t).all() for t in (out.kp2d, out.vel, out.acc))


def test_keypoint_pvanet_low_conf_and_nan_inputs() -> None:
    model = PVANet(_small_kp_cfg()).eval()
    b = _toy_kp_batch(1, 10)
    b["kp_conf"][0, 3, :5] = 0.0
    b["kp_feat"][0, 3, :5] = float("nan")
    out = model(b)
    assert torch.isfinite(out.kp2d).all() and torch.isfinite(out.vel).all()


def test_keypoint_pvanet_training_reduces_loss() -> None:
    torch.manual_seed(0)
    model = PVANet(_small_kp_cfg())
    b = _toy_kp_batch(2, 32)
    opt, sched = make_optimizer(model, total_steps=100, lr=2e-3)
    hist = [train_step(model, b, opt, scheduler=sched)["loss"] for _ in range(40)]
    assert hist[-1] < 0.7 * hist[0], hist


def test_keypoint_features_roundtrip() -> None:
    kp = torch.tensor([[[[320.0, 240.0], [400.0, 100.0]]]])
    c = torch.tensor([[[300.0, 200.0]]])
    s = torch.tensor([[200.0]])
    K = torch.tensor([[1000.0, 0, 320.0], [0, 1000.0, 240.0], [0, 0, 1]])
    f = make_keypoint_features(kp, c, s, K)
    assert f.shape == (1, 1, 2, 4)
    assert torch.allclose(f[0, 0, 0], torch.tensor([0.1, 0.2, 0.0, 0.0]))
    assert torch.allclose(f[0, 0, 1, 2:], torch.tensor([0.08, -0.14]))
    assert torch.allclose(keypoints_to_pixels(f[..., :2], c, s), kp)
    f2 = make_keypoint_features(kp, c, s, torch.tensor([[[1000.0, 1000.0, 320.0, 240.0]]]))
    assert torch.allclose(f, f2)


# ------------------------------------------------------------------------------ image model
def _toy_img_batch(model: PVANet, B: int = 1, L: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    images = torch.randn(B, L, 3, 64, 48, generator=g)
    kp = (torch.rand(B, L, J, 2, generator=g) - 0.5) * torch.tensor([0.6, 0.8])
    return {"images": images, "kp2d": kp, "vel": torch.randn(B, L, J, 3, generator=g),
            "acc": torch.randn(B, L, J, 3, generator=g), "valid": torch.ones(B, L, dtype=torch.bool)}


def test_image_pvanet_shapes_and_frozen_training() -> None:
    torch.manual_seed(0)
    for mode in ("spatial", "token"):
        model = PVANet(_tiny_img_cfg(temporal_mode=mode))
        b = _toy_img_batch(model, B=1, L=3)
        out = model(b)
        assert out.heatmaps is not None and out.heatmaps.shape == (1, 3, J, 16, 12)
        assert out.kp2d.shape == (1, 3, J, 2) and out.kp_score.shape == (1, 3, J)
        assert out.vel.shape == (1, 3, J, 3) and out.acc.shape == (1, 3, J, 3)
        backbone = {k: v.clone() for k, v in model.encoder.state_dict().items()}
        assert not any(p.requires_grad for p in model.encoder.parameters())
        opt, _ = make_optimizer(model, total_steps=100, lr=1e-3)
        cfg = PVALossConfig(heatmap_scale=100.0)
        hist = [train_step(model, b, opt, loss_cfg=cfg)["loss"] for _ in range(12)]
        assert hist[-1] < hist[0], (mode, hist)
        assert not model.encoder.training  # frozen backbone stays in eval mode
        for k, v in model.encoder.state_dict().items():
            assert torch.equal(v, backbone[k]), k


def test_image_pvanet_soft_argmax_differentiable() -> None:
    model = PVANet(_tiny_img_cfg(soft_argmax=True))
    out = model(_toy_img_batch(model, L=2))
    out.kp2d.sum().backward()
    assert model.kp_head.conv.weight.grad is not None


# ------------------------------------------------------------------------------ heatmaps
def test_argmax_decoding_constructed_heatmap() -> None:
    h, w = 64, 48
    hm = torch.zeros(2, J, h, w)
    rows = torch.randint(0, h, (2, J))
    cols = torch.randint(0, w, (2, J))
    for b in range(2):
        for j in range(J):
            hm[b, j, rows[b, j], cols[b, j]] = 1.0 + j
    kp, score = argmax_decode(hm)
    expect = heatmap_to_norm(torch.stack((cols, rows), -1).float(), h, w)
    assert torch.allclose(kp, expect)
    assert torch.allclose(score, torch.arange(1.0, J + 1).expand(2, J))
    # the corner cells map to the crop limits (half a cell inside)
    corner = heatmap_to_norm(torch.tensor([[0.0, 0.0], [w - 1.0, h - 1.0]]), h, w)
    assert torch.allclose(corner, torch.tensor([[-0.375 + 0.5 / h, -0.5 + 0.5 / h], [0.375 - 0.5 / h, 0.5 - 0.5 / h]]))
    # rendered Gaussian -> argmax / soft-argmax recover the keypoint
    kp_t = torch.tensor([[0.1, -0.2], [-0.3, 0.4]])
    hm_g = render_gaussian_heatmaps(kp_t, h, w, sigma=2.0)
    assert hm_g.max() <= 1.0
    kp_a, _ = argmax_decode(hm_g)
    assert (kp_a - kp_t).abs().max() <= 0.5 / h + 1e-6
    kp_s, _ = soft_argmax_decode(hm_g, beta=50.0)
    assert (kp_s - kp_t).abs().max() < 0.5 / h
    assert torch.allclose(
        norm_to_heatmap(heatmap_to_norm(torch.tensor([3.0, 7.0]), h, w), h, w), torch.tensor([3.0, 7.0])
    )


# ------------------------------------------------------------------------------ losses
def _out_from(t: dict[str, torch.Tensor], heatmaps: torch.Tensor | None = None) -> PVAOutput:
    return PVAOutput(kp2d=t["kp2d"].clone(), vel=torch.nan_to_num(t["vel"]).clone(),
                     acc=torch.nan_to_num(t["acc"]).clone(), heatmaps=heatmaps)


def test_losses_zero_at_target_and_masks() -> None:
    b = _toy_kp_batch(2, 12)
    total, terms = pva_losses(_out_from(b), b)
    assert float(total) == 0.0 and all(float(v) == 0.0 for v in terms.values())

    # heatmap variant
    hm = render_gaussian_heatmaps(b["kp2d"], 16, 12)
    tb = dict(b, heatmaps=hm)
    total, _ = pva_losses(_out_from(b, hm.clone()), tb)
    assert float(total) == 0.0

    # vel at index 0 and acc at 0 / L-1 are not supervised
    out = _out_from(b)
    out.vel[:, 0] += 5.0
    out.acc[:, 0] += 5.0
    out.acc[:, -1] += 5.0
    total, _ = pva_losses(out, b)
    assert float(total) == 0.0

    # padded frames are ignored, valid ones are not
    b["valid"][1, 8:] = False
    b["vel"][1, 8:] = float("nan")
    out = _out_from(b)
    out.kp2d[1, 8:] += 3.0
    out.vel[1, 8:] += 3.0
    out.acc[1, 8:] += 3.0
    total, terms = pva_losses(out, b)
    assert float(total) == 0.0 and torch.isfinite(total)
    out.vel[1, 7] += 1.0  # last valid frame: vel supervised, acc not (needs t+1)
    out.acc[1, 7] += 1.0
    total, terms = pva_losses(out, b)
    assert float(terms["L_V"]) > 0 and float(terms["L_A"]) == 0.0
    out.kp2d[0, 3] += 0.1
    _, terms = pva_losses(out, b)
    assert float(terms["L_H"]) > 0 and float(terms["L_tgm"]) > 0
    # zero joint weight removes a joint from L_H
    b2 = _toy_kp_batch(1, 6)
    o2 = _out_from(b2)
    o2.kp2d[0, :, 4] += 1.0
    b2["kp2d_weight"][0, :, 4] = 0.0
    assert float(pva_losses(o2, b2)[0]) == 0.0
    # alphas weight the terms
    o3 = _out_from(b2)
    o3.vel[0, 2] += 1.0
    t1 = pva_losses(o3, b2, PVALossConfig(alpha_v=1.0))[0]
    t2 = pva_losses(o3, b2, PVALossConfig(alpha_v=3.0))[0]
    assert float(t2) == pytest.approx(3 * float(t1))


def test_tgm_penalizes_jitter_not_offset() -> None:
    b = _toy_kp_batch(1, 10)
    out = _out_from(b)
    out.kp2d += 0.05  # constant offset: L_H > 0 but L_tgm = 0
    _, terms = pva_losses(out, b)
    assert float(terms["L_H"]) > 0 and float(terms["L_tgm"]) == pytest.approx(0.0, abs=1e-10)


# ------------------------------------------------------------------------------ stats, checkpoint
def test_target_stats_and_denormalize() -> None:
    model = PVANet(_small_kp_cfg())
    vel = torch.randn(500, J, 3) * 2.0 + 1.0
    acc = torch.randn(500, J, 3) * 10.0
    vel[0] = float("nan")
    model.stats.fit(vel, acc)
    assert model.stats.vel_std.mean().item() == pytest.approx(2.0, rel=0.1)
    nv, na = model.normalize_targets(vel[1:], acc)
    out = PVAOutput(kp2d=torch.zeros(1, 499, J, 2), vel=nv[None], acc=na[None])
    den = model.denormalize(out)
    assert not den.normalized
    assert torch.allclose(den.vel[0], vel[1:], atol=1e-4) and torch.allclose(den.acc[0], acc, atol=1e-3)
    g = TargetStats().fit(vel, acc, mode="global")
    assert torch.allclose(g.vel_std, g.vel_std.flatten()[0].expand(J, 3))


def test_save_load_roundtrip(tmp_path) -> None:
    torch.manual_seed(0)
    model = PVANet(_small_kp_cfg()).eval()
    model.stats.set(torch.full((J, 3), 0.5), torch.full((J, 3), 2.0), torch.zeros(J, 3), torch.full((J, 3), 7.0))
    extra = {"pce_range": {"vel": [-3.0, 3.0], "acc": [-40.0, 40.0]}, "fps": 30, "note": "toy"}
    path = save_model(tmp_path / "sub" / "pva.pt", model, extra)
    assert path.exists() and not list(path.parent.glob("*.tmp"))
    loaded, ex = load_model(path)
    assert ex == extra
    assert loaded.config == model.config
    b = _toy_kp_batch(1, 16)
    with torch.no_grad():
        o1, o2 = model.denormalize(model(b)), loaded.denormalize(loaded(b))
    for a, c in ((o1.kp2d, o2.kp2d), (o1.vel, o2.vel), (o1.acc, o2.acc)):
        assert torch.equal(a, c)
    assert torch.equal(loaded.stats.acc_std, torch.full((J, 3), 7.0))
    with pytest.raises(TypeError):
        save_model(tmp_path / "bad.pt", model, {"obj": object()})


def test_save_load_image_model(tmp_path) -> None:
    model = PVANet(_tiny_img_cfg()).eval()
    path = save_model(tmp_path / "img.pt", model, {})
    loaded, _ = load_model(path)
    b = _toy_img_batch(model, L=2)
    with torch.no_grad():
        assert torch.equal(model(b).heatmaps, loaded(b).heatmaps)


# ------------------------------------------------------------------------------ optimizer
def test_step_schedule() -> None:
    assert step_lr_factor(0, 100) == 1.0
    assert step_lr_factor(39, 100) == 1.0
    assert step_lr_factor(40, 100) == 0.5
    assert step_lr_factor(60, 100) == 0.25
    assert step_lr_factor(99, 100) == 0.125
    model = PVANet(_small_kp_cfg())
    opt, sched = make_optimizer(model, total_steps=10)
    assert opt.param_groups[0]["lr"] == pytest.approx(2e-4)
    lrs = []
    for _ in range(10):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[3] == pytest.approx(2e-4) and lrs[4] == pytest.approx(1e-4) and lrs[8] == pytest.approx(2.5e-5)


# ------------------------------------------------------------------------------ HF loader
def _hf_state_dict(dim: int, depth: int, grid: tuple[int, int], head_in: int, seed: int = 0,
                   hf_mlp_names: bool = True) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)

    def r(*s: int) -> torch.Tensor:
        return torch.randn(*s, generator=g)

    sd: dict[str, torch.Tensor] = {
        "backbone.embeddings.patch_embeddings.projection.weight": r(dim, 3, 16, 16),
        "backbone.embeddings.patch_embeddings.projection.bias": r(dim),
        "backbone.embeddings.position_embeddings": r(1, grid[0] * grid[1] + 1, dim),
        "backbone.layernorm.weight": r(dim),
        "backbone.layernorm.bias": r(dim),
    }
    for i in range(depth):
        p = f"backbone.encoder.layer.{i}."
        for n in ("query", "key", "value"):
            sd[p + f"attention.attention.{n}.weight"] = r(dim, dim)
            sd[p + f"attention.attention.{n}.bias"] = r(dim)
        sd[p + "attention.output.dense.weight"] = r(dim, dim)
        sd[p + "attention.output.dense.bias"] = r(dim)
        for n in ("layernorm_before", "layernorm_after"):
            sd[p + f"{n}.weight"] = r(dim)
            sd[p + f"{n}.bias"] = r(dim)
        fc1, fc2 = ("mlp.fc1", "mlp.fc2") if hf_mlp_names else ("intermediate.dense", "output.dense")
        sd[p + f"{fc1}.weight"] = r(4 * dim, dim)
        sd[p + f"{fc1}.bias"] = r(4 * dim)
        sd[p + f"{fc2}.weight"] = r(dim, 4 * dim)
        sd[p + f"{fc2}.bias"] = r(dim)
    c = 32
    sd["head.deconv1.weight"] = r(head_in, c, 4, 4)
    sd["head.deconv2.weight"] = r(c, c, 4, 4)
    for n in ("batchnorm1", "batchnorm2"):
        sd[f"head.{n}.weight"] = r(c)
        sd[f"head.{n}.bias"] = r(c)
        sd[f"head.{n}.running_mean"] = r(c)
        sd[f"head.{n}.running_var"] = r(c).abs()
        sd[f"head.{n}.num_batches_tracked"] = torch.tensor(7)
    sd["head.conv.weight"] = r(J, c, 1, 1)
    sd["head.conv.bias"] = r(J)
    return sd


def test_load_vitpose_hf_synthetic(tmp_path) -> None:
    model = PVANet(_tiny_img_cfg())  # tiny: dim 64, depth 2; 64x48 -> 4x3 grid
    sd = _hf_state_dict(64, 2, (4, 3), head_in=64)
    path = tmp_path / "pytorch_model.bin"
    torch.save(sd, path)
    rep = load_vitpose_hf(model, tmp_path)  # folder form
    assert len(rep.loaded) == len(sd) and not rep.skipped
    enc = model.encoder
    assert torch.equal(enc.blocks[1].attn.key.weight, sd["backbone.encoder.layer.1.attention.attention.key.weight"])
    assert torch.equal(enc.blocks[0].fc2.bias, sd["backbone.encoder.layer.0.mlp.fc2.bias"])
    assert torch.equal(enc.pos_embed, sd["backbone.embeddings.position_embeddings"])
    assert torch.equal(model.kp_head.batchnorm2.running_var, sd["head.batchnorm2.running_var"])
    assert not any(p.requires_grad for p in enc.parameters())  # still frozen

    # ViT-style MLP aliases, bare encoder target (head skipped), pos-embed resize from 256x192
    enc2 = ViTPoseEncoder("tiny", image_size=(64, 48))
    sd2 = _hf_state_dict(64, 2, (16, 12), head_in=64, hf_mlp_names=False)
    rep2 = load_vitpose_hf(enc2, sd2)
    assert all(k.startswith("head.") for k in rep2.skipped) and rep2.skipped
    assert enc2.pos_embed.shape == (1, 13, 64)
    assert torch.equal(enc2.blocks[0].fc1.weight, sd2["backbone.encoder.layer.0.intermediate.dense.weight"])
    with torch.no_grad():
        y = enc2({"images": torch.randn(1, 2, 3, 64, 48)})
    assert y.feature_map.shape == (1, 2, 64, 4, 3) and torch.isfinite(y.feature_map).all()


def test_load_vitpose_hf_errors() -> None:
    model = PVANet(_tiny_img_cfg())
    sd = _hf_state_dict(64, 2, (4, 3), head_in=64)
    bad = dict(sd)
    bad["backbone.encoder.layer.0.mlp.experts.0.weight"] = torch.zeros(3)
    bad["something.else"] = torch.zeros(1)
    with pytest.raises(VitPoseLoadError, match="something.else"):
        load_vitpose_hf(model, bad)
    missing = {k: v for k, v in sd.items() if "layer.1." not in k}
    with pytest.raises(VitPoseLoadError, match="not provided"):
        load_vitpose_hf(model, missing)
    wrong = _hf_state_dict(64, 3, (4, 3), head_in=64)  # one layer too many
    with pytest.raises(VitPoseLoadError, match="unmatched"):
        load_vitpose_hf(model, wrong)
    kp_model = PVANet(_small_kp_cfg())
    with pytest.raises(VitPoseLoadError):
        load_vitpose_hf(kp_model, sd)
    # head width mismatch -> clear error, and load_head=False works
    model2 = PVANet(_tiny_img_cfg(d_model=32, n_heads=2))
    with pytest.raises(VitPoseLoadError, match="shape mismatch"):
        load_vitpose_hf(model2, sd)
    rep = load_vitpose_hf(model2, sd, load_head=False)
    assert rep.skipped and math.isfinite(float(model2.encoder.norm.weight.sum()))
