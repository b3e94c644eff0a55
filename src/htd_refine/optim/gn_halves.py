"""The Gauss–Newton assembly's frame chunks, optionally as two halves in two threads (issue 22: the second core).

:func:`~.solver_lm.gn_system` and the contact IK's :meth:`~.ik_gn.IKProblem.system` add each chunk of frames'
residuals into ``E``, ``g (T,n)`` and the band ``Hb (T,4,n,n)``. A chunk ``[s, e)`` writes rows ``s … e+2`` (a
residual spans up to 4 frames), so two halves cannot share the arrays near their seam. From :data:`MIN_FRAMES`
frames on, the lower half ``[0, h)`` is assembled into private arrays of ``h + 3`` rows while the upper half
``[h, T)`` is written in place; the private rows are added afterwards. With two threads allowed
(:func:`.blocktri_split.set_halves`) the lower half runs in a second thread: torch releases the GIL inside its
ops, and the solver runs with one intra-op thread (``solver_lm._one_thread``), so the halves use one core each.
With one thread the same halves run one after the other: the same operations in the same order, so the system
is the same bits whatever the thread count (issue 22, round 10). Against a loop over all the chunks in turn, the
seam rows and ``E`` are summed in another order: float rounding.
"""
from __future__ import annotations

from typing import Callable

import torch

from .blocktri_split import in_two

#: below this many frames the chunks in turn (the halves' threads and the seam's extra arrays would cost more
#: than they save)
MIN_FRAMES = 200

Chunk = Callable[[int, int, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def assemble(T: int, chunk: int, add: Chunk, E: torch.Tensor, g: torch.Tensor, Hb: torch.Tensor) -> torch.Tensor:
    """``E`` after ``E = add(s, e, E, g, Hb)`` for the chunks ``[s, e)`` of ``[0, T)``; g and Hb updated in place."""
    if T < MIN_FRAMES:
        for s in range(0, T, chunk):
            E = add(s, min(T, s + chunk), E, g, Hb)
        return E
    h = T // 2
    grad = torch.is_grad_enabled()  # grad mode is per thread: the second one gets the caller's

    def lower():
        rows = min(T, h + 3)
        gA, HbA, EA = g.new_zeros(rows, *g.shape[1:]), Hb.new_zeros(rows, *Hb.shape[1:]), E.new_zeros(())
        with torch.set_grad_enabled(grad):
            for s in range(0, h, chunk):
                EA = add(s, min(h, s + chunk), EA, gA, HbA)
        return EA, gA, HbA

    def upper():
        EB = E.new_zeros(())
        with torch.set_grad_enabled(grad):
            for s in range(h, T, chunk):
                EB = add(s, min(T, s + chunk), EB, g, Hb)
        return EB

    (EA, gA, HbA), EB = in_two(lower, upper)
    g[:gA.shape[0]] += gA
    Hb[:HbA.shape[0]] += HbA
    return E + EA + EB
