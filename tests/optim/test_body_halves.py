"""The body's forward and backward pass in two halves of frames (optim/body_halves.py): the same bits in one thread
or two, the one-pass energy and gradient to rounding."""
import pytest
import torch

from htd_refine.optim import blocktri_split, body_halves
from htd_refine.optim.ik_gn import IKProblem
from tests.helpers.solver import _problem


@pytest.fixture
def short_halves(monkeypatch):
    monkeypatch.setattr(body_halves, "MIN_FRAMES", 8)
    prev = blocktri_split.set_halves(1)
    yield
    blocktri_split.set_halves(prev)


def _energy_and_grad(energy, x):
    xr = x.detach().requires_grad_(True)
    with torch.enable_grad():
        E, _ = energy(xr)
        (g,) = torch.autograd.grad(E, xr)
    with torch.no_grad():
        E_ng = energy(x)[0]
    return E.detach(), g, E_ng


def _three_ways(energy, x, monkeypatch):
    """(one pass, halves in turn, halves in two threads) of (E, ∂E/∂x, E without grad)."""
    monkeypatch.setattr(body_halves, "MIN_FRAMES", 10 ** 9)
    whole = _energy_and_grad(energy, x)
    monkeypatch.setattr(body_halves, "MIN_FRAMES", 8)
    one = _energy_and_grad(energy, x)
    blocktri_split.set_halves(2)
    two = _energy_and_grad(energy, x)
    blocktri_split.set_halves(1)
    return whole, one, two


def _check(whole, one, two):
    assert all(torch.equal(a, b) for a, b in zip(one, two))  # one thread or two: the same bits
    E, g, E_ng = one
    assert torch.equal(E, E_ng)  # with or without the graph
    assert float(E) == pytest.approx(float(whole[0]), rel=1e-13)
    assert torch.allclose(g, whole[1], rtol=1e-11, atol=1e-13 * float(whole[1].abs().max()))
    assert float(g.abs().max()) > 0


def test_refinement_energy_and_gradient_in_halves(short_halves, monkeypatch):
    prob = _problem(31)  # odd: halves of 15 and 16 frames
    x = prob.x_init + 0.01 * torch.randn(prob.x_init.shape, dtype=torch.float64,
                                         generator=torch.Generator().manual_seed(0))
    _check(*_three_ways(prob.energy, x, monkeypatch))


def test_ik_energy_and_gradient_in_halves(short_halves, monkeypatch):
    prob = _problem(30)
    T, D = prob.T, prob.D
    gen = torch.Generator().manual_seed(1)
    o = prob.body(prob.x_init[:, D:D + 3], prob.x_init[:, :D], prob.x_init[:, D + 3:D + 6], prob.betas)
    ik = IKProblem(prob.body, D, prob.betas, prob.x_init, torch.cat((o.joints, o.coco17), 1),
                   torch.randn(T, 8, 3, dtype=torch.float64, generator=gen) * 0.01
                   + torch.cat((o.coco17[:, [15, 16, 9, 10]], o.feet), 1),
                   torch.ones(8, dtype=torch.float64), 1.0, 0.1, 1.0, 0.01)
    x = prob.x_init + 0.01 * torch.randn(prob.x_init.shape, dtype=torch.float64, generator=gen)
    _check(*_three_ways(ik.energy, x, monkeypatch))


def test_body_output_fields_and_per_frame_betas(short_halves):
    """Every field of the body's output is the one-pass value; per-frame betas are cut with the frames; a parameter
    without grad gets none, and an output the energy does not use costs no gradient."""
    prob = _problem(20)
    body, D = prob.body, prob.D
    x = prob.x_init
    parts = (x[:, D:D + 3], x[:, :D], x[:, D + 3:D + 6])
    betas = None
    if getattr(body, "num_betas", 0):
        betas = 0.1 * torch.randn(20, body.num_betas, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    want = body(*parts, betas)
    got = body_halves.body_forward(body, *parts, betas)
    for f in ("joints", "coco17", "feet", "rotmats"):
        assert torch.allclose(getattr(got, f), getattr(want, f), rtol=0, atol=1e-12), f
    go = parts[0].detach().requires_grad_(True)
    with torch.enable_grad():
        o = body_halves.body_forward(body, go, parts[1], parts[2], betas)
        (g,) = torch.autograd.grad(o.feet.sum(), go)
        o1 = body(go, parts[1], parts[2], betas)
        (g1,) = torch.autograd.grad(o1.feet.sum(), go)
    assert torch.allclose(g, g1, rtol=1e-12, atol=1e-12)


def test_short_sequences_take_one_pass(monkeypatch):
    calls = []
    prob = _problem(12)
    real = prob.body.forward
    monkeypatch.setattr(prob.body, "forward", lambda *a: calls.append(a[0].shape[0]) or real(*a))
    with torch.no_grad():
        prob.energy(prob.x_init)
    assert calls == [12]
    monkeypatch.setattr(body_halves, "MIN_FRAMES", 8)
    calls.clear()
    with torch.no_grad():
        prob.energy(prob.x_init)
    assert calls == [6, 6]


def test_backward_through_the_halves_imports_no_sympy():
    """torch.autograd.grad with grad_outputs imports torch.fx's symbolic shapes and sympy (≈ 0.45 s once per
    process); the halves' backward pass calls the engine without that check."""
    import os
    import subprocess
    import sys

    code = ("import sys, torch\n"
            "from htd_refine.optim import body_halves\n"
            "from tests.helpers.solver import _problem\n"
            "body_halves.MIN_FRAMES = 8\n"
            "p = _problem(20)\n"
            "x = p.x_init.detach().requires_grad_(True)\n"
            "E, _ = p.energy(x)\n"
            "(g,) = torch.autograd.grad(E, x)\n"
            "print(bool(g.abs().max() > 0), [m for m in ('sympy', 'torch.fx.experimental.symbolic_shapes') "
            "if m in sys.modules])\n")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join((os.path.join(root, "src"), root))}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                         cwd=root)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[-2] == "True []", out.stdout
