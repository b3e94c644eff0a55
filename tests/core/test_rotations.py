"""core.rotations reproduces roma's two conversions bit for bit (values and gradients), without torch._dynamo."""
import subprocess
import sys

import pytest
import torch

from htd_refine.core import rotations

roma = pytest.importorskip("roma", reason="roma is the reference these conversions are compared with")


def _rotvecs(dtype):
    g = torch.Generator().manual_seed(0)
    v = torch.randn(500, 3, generator=g, dtype=dtype) * 1.5
    v[:10] *= 1e-8  # the first-order branch
    v[10:20] = v[10:20] / v[10:20].norm(dim=-1, keepdim=True) * (torch.pi - 1e-4)  # near pi
    v[20] = 0
    return v


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rotvec_to_rotmat_matches_roma(dtype):
    v = _rotvecs(dtype).requires_grad_(True)
    R = rotations.rotvec_to_rotmat(v)
    R0 = roma.rotvec_to_rotmat(v)
    assert torch.equal(R, R0)
    w = torch.randn_like(R)
    g, = torch.autograd.grad((R * w).sum(), v)
    g0, = torch.autograd.grad((R0 * w).sum(), v)
    assert torch.equal(g, g0)
    assert rotations.rotvec_to_rotmat(v[0].detach()).shape == (3, 3)
    assert rotations.rotvec_to_rotmat(v.detach().reshape(5, 100, 3)).shape == (5, 100, 3, 3)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rotmat_to_rotvec_matches_roma(dtype):
    R = roma.rotvec_to_rotmat(_rotvecs(dtype)).requires_grad_(True)
    v = rotations.rotmat_to_rotvec(R)
    v0 = roma.rotmat_to_rotvec(R)
    assert torch.equal(v, v0)
    g, = torch.autograd.grad(v.sum(), R)
    g0, = torch.autograd.grad(v0.sum(), R)
    assert torch.equal(g, g0)
    assert rotations.rotmat_to_rotvec(R.detach().reshape(4, 125, 3, 3)).shape == (4, 125, 3)


def test_refine_path_imports_no_dynamo_and_no_roma():
    code = ("import sys, htd_refine.optim, htd_refine.io.readers, htd_refine.cues.predict, htd_refine.body, "
            "htd_refine.io.npz, htd_refine.optim.windowed; "
            "bad = [m for m in ('torch._dynamo', 'roma', 'matplotlib', 'av', 'ray', 'PIL.Image') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"the refine path imported {out}"
