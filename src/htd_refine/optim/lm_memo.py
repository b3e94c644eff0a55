"""The true energy of an LM problem at its trial points, each point's evaluation kept for what follows it.

Why (issue 22: fewer body forward passes). The LM loop of :mod:`.solver_lm` evaluates the energy at
every trial point; an accepted point is then evaluated again, by the same forward pass through the
body, for the chord step's exact gradient (forward + backward), for the history row of the caller's
``on_accept`` (``refine_lm.run_lm``) and for the final report (the terms, the last gradient). Here the
trial's forward pass is recorded with its autograd graph, and those later uses read it: the same
operations on the same values, so the energies, terms and gradients are bit-identical to evaluating
again (``tests/optim/test_lm_memo.py``), one forward pass fewer each time.

Only the last point evaluated is kept (one graph at a time); :meth:`EnergyMemo.forget` drops it before
the Gauss–Newton system is built, so the graph never coexists with the Jacobians (peak memory).
"""
from __future__ import annotations

from typing import Optional

import torch


class EnergyMemo:
    """``prob.energy`` at trial points (see the module docstring).

    keep_graph: record each evaluation's autograd graph, so :meth:`grad` at that point needs no new
    forward pass (costs the graph's recording on points that are never differentiated)."""

    def __init__(self, prob, keep_graph: bool = True):
        self.prob, self.keep_graph = prob, keep_graph
        self._x: Optional[torch.Tensor] = None  # the last point evaluated (the caller's tensor, by identity)
        self._xr: Optional[torch.Tensor] = None  # its leaf with the graph, or None
        self._out = None  # (total, terms) there
        self._g: Optional[torch.Tensor] = None  # ∂E/∂x there, once taken

    def forget(self) -> None:
        self._x = self._xr = self._out = self._g = None

    def _eval(self, x: torch.Tensor, graph: Optional[bool] = None) -> tuple:
        if self._x is x:
            return self._out
        self._g = None
        if self.keep_graph if graph is None else graph:
            with torch.enable_grad():
                xr = x.detach().requires_grad_(True)
                out = self.prob.energy(xr)
        else:
            xr, out = None, self.prob.energy(x)
        self._x, self._xr, self._out = x, xr, out
        return out

    def value(self, x: torch.Tensor, graph: Optional[bool] = None) -> float:
        """The energy at x (a float); ``graph``: record its graph (None: ``keep_graph``)."""
        return float(self._eval(x, graph)[0].detach())

    def terms(self, x: torch.Tensor) -> tuple:
        """(total, terms) at x, detached; from memory when x is the last point evaluated."""
        total, terms = self._eval(x)
        return total.detach(), {k: (v.detach() if torch.is_tensor(v) else v) for k, v in terms.items()}

    def grad(self, x: torch.Tensor) -> torch.Tensor:
        """∂E/∂x at x (full gradient, not half): from x's recorded graph when there is one, else a new
        forward and backward pass (:func:`true_grad`); kept for x."""
        if self._x is x and self._g is not None:
            return self._g
        if self._x is x and self._xr is not None:
            (g,) = torch.autograd.grad(self._out[0], self._xr)
            self._xr, self._g = None, g  # the graph's buffers are freed by the backward pass
            return g
        return true_grad(self.prob, x)


def true_grad(prob, x: torch.Tensor) -> torch.Tensor:
    """∂E/∂x at x by a new forward and backward pass of ``prob.energy`` (full gradient, not half)."""
    with torch.enable_grad():
        xr = x.detach().clone().requires_grad_(True)
        (g,) = torch.autograd.grad(prob.energy(xr)[0], xr)
    return g
