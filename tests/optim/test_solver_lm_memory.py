"""The LM drops its last CPU factor before it builds the next Gauss–Newton system (issue 22: the factor's blocks
would hold the heap open while the system's arrays fault in fresh pages); a torch factor is still recycled."""
import weakref

import torch

import htd_refine.optim.solver_lm as S
from htd_refine.optim.banded import BlockTriFactor
from tests.helpers.solver import _problem


def test_no_cpu_factor_alive_while_the_next_system_is_built(monkeypatch):
    prob = _problem(T=30)
    made, alive_at_system = [], []
    real_make, real_system = S.make_factor, type(prob).system

    def make(Hb, method="blocktri", reuse=None):
        f = real_make(Hb, method, reuse=reuse)
        made.append(weakref.ref(f))
        return f

    def system(self, x, **kw):
        alive_at_system.append(sum(r() is not None for r in made))
        return real_system(self, x, **kw)

    monkeypatch.setattr(S, "make_factor", make)
    monkeypatch.setattr(type(prob), "system", system)
    x, info = S.lm_solve(prob, S.LMSettings(max_iters=4, chord_steps=0, ftol=1e-15, gtol=1e-12))
    assert info["full_iters"] >= 2 and len(alive_at_system) >= 2
    assert all(not r().recyclable for r in made if r() is not None)
    assert alive_at_system == [0] * len(alive_at_system)


def test_a_torch_factor_is_still_recycled():
    Hb = torch.zeros(9, 4, 2, 2, dtype=torch.float64)
    Hb[:, 0] = torch.eye(2, dtype=torch.float64)
    cpu, tor = BlockTriFactor(Hb), BlockTriFactor(Hb, backend="torch")
    assert not cpu.recyclable and tor.recyclable
