"""The Gauss–Newton assembly as two halves (optim/gn_halves.py): the same bits in one thread or two, the chunk
loop's system to rounding."""
import pytest
import torch

from htd_refine.optim import blocktri_split, gn_halves
from htd_refine.optim.ik_gn import IKProblem
from htd_refine.optim.solver_lm import gn_system
from tests.helpers.solver import _problem


@pytest.fixture
def two_halves(monkeypatch):
    monkeypatch.setattr(gn_halves, "MIN_FRAMES", 8)
    prev = blocktri_split.set_halves(2)
    yield
    blocktri_split.set_halves(prev)


def test_assemble_adds_every_chunk_once_across_the_seam(two_halves):
    """Residual u spans frames u..u+3, so a chunk [s, e) writes rows s..e+2: the seam rows get both halves'
    parts, every other row its own; E sums every chunk; the caller's grad mode reaches both threads."""
    T, seen = 23, []

    def add(s, e, E, g, Hb):
        seen.append(torch.is_grad_enabled())
        for u in range(s, e):
            f = min(T, u + 4)
            g[u:f] += u + 1.0
            Hb[u:f, 0] += 1.0
            Hb[u, 1] += u
        return E + (e - s)

    for chunk in (5, 100):
        for halves in (1, 2):
            blocktri_split.set_halves(halves)
            g, Hb = torch.zeros(T, 2, dtype=torch.float64), torch.zeros(T, 4, 3, 3, dtype=torch.float64)
            with torch.no_grad():
                E = gn_halves.assemble(T, chunk, add, torch.zeros((), dtype=torch.float64), g, Hb)
            assert float(E) == T
            if halves == 1:
                want_g, want_H = g.clone(), Hb.clone()
            else:
                assert torch.equal(g, want_g) and torch.equal(Hb, want_H)
    assert seen and not any(seen)


def _three_ways(system, monkeypatch):
    """(two threads, one thread, the chunks in turn) of ``system()``: the halves' systems (E, g, Hb)."""
    blocktri_split.set_halves(2)
    two = [t.clone() for t in system()]
    blocktri_split.set_halves(1)
    one = [t.clone() for t in system()]
    monkeypatch.setattr(gn_halves, "MIN_FRAMES", 10 ** 9)
    loop = [t.clone() for t in system()]
    monkeypatch.setattr(gn_halves, "MIN_FRAMES", 8)
    return two, one, loop


def _same_bits_and_near_the_loop(two, one, loop):
    """One thread runs the same halves in turn: the two threads' system bit for bit; the chunk loop sums the
    seam rows and E in another order (rounding)."""
    assert all(torch.equal(a, b) for a, b in zip(two, one))
    (E2, g2, H2), (E1, g1, H1) = two, loop
    assert float(E2) == pytest.approx(float(E1), rel=1e-13)
    assert torch.allclose(g2, g1, rtol=1e-12, atol=1e-14 * float(g1.abs().max()))
    assert torch.allclose(H2, H1, rtol=1e-12, atol=1e-14 * float(H1.abs().max()))


def test_solver_system_in_two_halves_equals_the_serial_one(two_halves, monkeypatch):
    prob = _problem(30)
    x = prob.x_init + 0.01 * torch.randn(prob.x_init.shape, dtype=torch.float64,
                                         generator=torch.Generator().manual_seed(0))
    for chunk in (7, 1000):
        _same_bits_and_near_the_loop(*_three_ways(lambda: gn_system(prob, x, chunk=chunk), monkeypatch))


def test_ik_system_in_two_halves_equals_the_serial_one(two_halves, monkeypatch):
    prob = _problem(30)
    T, D = prob.T, prob.D
    gen = torch.Generator().manual_seed(1)
    o = prob.body(prob.x_init[:, D:D + 3], prob.x_init[:, :D], prob.x_init[:, D + 3:D + 6], prob.betas)
    X_ref = torch.cat((o.joints, o.coco17), 1)
    ik = IKProblem(prob.body, D, prob.betas, prob.x_init, X_ref, torch.randn(T, 8, 3, dtype=torch.float64,
                   generator=gen) * 0.01 + torch.cat((o.coco17[:, [15, 16, 9, 10]], o.feet), 1),
                   torch.ones(8, dtype=torch.float64), 1.0, 0.1, 1.0, 0.01)
    x = prob.x_init + 0.01 * torch.randn(prob.x_init.shape, dtype=torch.float64, generator=gen)
    _same_bits_and_near_the_loop(*_three_ways(lambda: ik.system(x, chunk=7), monkeypatch))
