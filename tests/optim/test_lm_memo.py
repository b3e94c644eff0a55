"""The LM loop's energy memo (optim/lm_memo.py): reusing an accepted point's forward pass changes no bit."""
import torch

from htd_refine.optim.lm_memo import EnergyMemo, true_grad
from htd_refine.optim.solver_lm import LMSettings, lm_solve
from tests.helpers.solver import _problem


def test_memo_gradient_and_terms_equal_a_new_evaluation_bit_for_bit():
    prob = _problem(12)
    x = prob.x_init + 0.01 * torch.randn_like(prob.x_init)
    memo = EnergyMemo(prob)
    with torch.no_grad():  # as inside the LM loop: the graph is recorded all the same
        E = memo.value(x)
        total, terms = memo.terms(x)
    assert memo._xr is not None and memo._xr.grad_fn is None and memo._out[0].grad_fn is not None
    t_ref, terms_ref = prob.energy(x)
    assert E == float(t_ref) and torch.equal(total, t_ref.detach())
    assert all(torch.equal(terms[k], terms_ref[k].detach()) for k in terms_ref)
    g = memo.grad(x)
    assert torch.equal(g, true_grad(prob, x))
    assert memo.grad(x) is g  # kept for x: the report's last gradient costs nothing either
    y = x + 0.001
    assert torch.equal(memo.grad(y), true_grad(prob, y))  # a point never evaluated: a new pass


def test_memo_forgets_and_reevaluates():
    prob = _problem(8)
    x = prob.x_init.clone()
    memo = EnergyMemo(prob, keep_graph=False)
    E = memo.value(x)
    assert memo._xr is None  # no graph: grad takes a new forward and backward pass
    assert torch.equal(memo.grad(x), true_grad(prob, x))
    memo.forget()
    assert memo._x is None and memo.value(x) == E


def test_lm_solve_with_and_without_recorded_graphs_is_bit_identical():
    """The chord steps' gradients from the recorded trial graphs are the ones a new pass would give."""
    prob = _problem(15)
    s = LMSettings(max_iters=4, ftol=1e-12, chord_below=2.0)
    x1, i1 = lm_solve(prob, s, memo=EnergyMemo(prob, keep_graph=True))
    x2, i2 = lm_solve(prob, s, memo=EnergyMemo(prob, keep_graph=False))
    assert any(h["kind"] == "chord" for h in i1["history"])  # the reuse was exercised
    assert torch.equal(x1, x2)
    assert [h["energy"] for h in i1["history"]] == [h["energy"] for h in i2["history"]]
