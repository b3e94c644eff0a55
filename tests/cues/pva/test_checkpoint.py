"""Packaging a PVA-Net model: fp16 on disk, the same predictions within fp16 rounding."""
import importlib.util
from pathlib import Path

import torch

from htd_refine.cues.pva.checkpoint import load_checkpoint, load_model, save_model
from htd_refine.cues.pva.model import PVANet, PVANetConfig

ROOT = Path(__file__).resolve().parents[3]


def _package_module():
    spec = importlib.util.spec_from_file_location("package_pva", ROOT / "scripts" / "package_pva.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_package_halves_and_keeps_outputs(tmp_path):
    torch.manual_seed(0)
    cfg = PVANetConfig(d_model=32, n_blocks=1, n_heads=2, dyn_dim=32, dyn_blocks=1, dyn_heads=2, kp_hidden=32)
    model = PVANet(cfg).eval()
    for p in model.parameters():  # heads start at zero: give them something to carry
        p.data.add_(0.05 * torch.randn_like(p))
    src = save_model(tmp_path / "m.pt", model, {"vel_range": [-1.0, 1.0]})
    dst = _package_module().package(src, tmp_path / "ship.pt", kp_head=False)
    ck = load_checkpoint(dst)
    assert all(v.dtype == torch.float16 for v in ck["state_dict"].values() if v.is_floating_point())
    assert ck["extra"]["use_kp_head"] is False and ck["extra"]["vel_range"] == [-1.0, 1.0]
    assert dst.stat().st_size < src.stat().st_size * 0.7
    a, _ = load_model(src)
    b, _ = load_model(dst)
    L = 16
    batch = {"kp_feat": torch.randn(1, L, 17, cfg.kp_feat_dim), "kp_conf": torch.rand(1, L, 17)}
    if cfg.init_feat_dim:
        batch["init_feat"] = torch.randn(1, L, 17, cfg.init_feat_dim)
    with torch.no_grad():
        oa, ob = a(batch), b(batch)
    assert torch.allclose(oa.vel, ob.vel, atol=2e-2, rtol=2e-2)
    assert (oa.vel - ob.vel).abs().max() > 0  # really rounded, not the same file


def test_package_refuses_overwriting_its_input(tmp_path):
    model = PVANet(PVANetConfig(d_model=32, n_blocks=1, n_heads=2, dyn_dim=32, dyn_blocks=1, dyn_heads=2, kp_hidden=32))
    src = save_model(tmp_path / "m.pt", model, {})
    mod = _package_module()
    assert mod.main([str(src), str(src)]) == 2
    assert load_checkpoint(src)["state_dict"]  # untouched
