"""The body's forward pass of an LM energy in two halves of frames, and its backward pass too (issue 22: the
second core).

Why: with the factorisation and the Gauss–Newton assembly split by frames (``blocktri_split.py``,
``gn_halves.py``), the energies of the LM's trial points and the chord steps' autograd gradients were the
largest part of the solves still on one core (round 10's profile: ≈ 0.24 s of CPU on the 1,000-frame walk,
most of it the body's forward kinematics and their backward pass). Frame t's points depend only on frame t's
parameters, so the body runs on frames ``[0, h)`` and ``[h, T)`` separately and the points are concatenated;
under autograd each half keeps its own graph (:class:`_Halves`) and the backward pass runs the two halves'
graphs, again one per thread.

As for the other halves, the split is chosen by length (:data:`MIN_FRAMES`), never by the thread count: with one
thread (:func:`.blocktri_split.set_halves`) the halves run one after the other, the same operations on the same
values, so energies and gradients are the same bits in one thread or two. Against one pass over all the frames
it is the same per-frame arithmetic on smaller batches.
"""
from __future__ import annotations

from dataclasses import fields
from typing import Optional

import torch

from .blocktri_split import in_two

#: below this many frames one pass (a second thread would cost more than it saves); as gn_halves.MIN_FRAMES
MIN_FRAMES = 200


def _betas_part(betas: Optional[torch.Tensor], T: int, sl: slice):
    """Per-frame betas (T, k) sliced with the frames; one shape for the sequence passed as is."""
    if betas is not None and betas.dim() == 2 and betas.shape[0] == T and T > 1:
        return betas[sl]
    return betas


def _cat(a, b):
    """One body output of the two halves' outputs (every field concatenated along frames)."""
    return type(a)(**{f.name: torch.cat((getattr(a, f.name), getattr(b, f.name))) for f in fields(a)})


def body_forward(body, global_orient: torch.Tensor, body_pose: torch.Tensor, transl: torch.Tensor,
                 betas: Optional[torch.Tensor] = None):
    """``body(global_orient, body_pose, transl, betas)``, in two halves of frames from :data:`MIN_FRAMES` on (CPU)."""
    T = global_orient.shape[0]
    if (T < MIN_FRAMES or global_orient.device.type != "cpu"
            or (betas is not None and torch.is_grad_enabled() and betas.requires_grad)):
        return body(global_orient, body_pose, transl, betas)
    h = T // 2
    parts = (global_orient, body_pose, transl)
    if torch.is_grad_enabled() and any(p.requires_grad for p in parts):
        meta: dict = {}
        out = _Halves.apply(body, betas, h, meta, *parts)
        return meta["cls"](**dict(zip(meta["names"], out)))

    def half(sl):
        with torch.no_grad():  # grad mode is per thread: the second one gets the caller's
            return body(*(p[sl] for p in parts), _betas_part(betas, T, sl))

    a, b = in_two(lambda: half(slice(0, h)), lambda: half(slice(h, None)))
    return _cat(a, b)


def _vjp(outs: tuple, grads: tuple, inputs: tuple) -> tuple:
    """``torch.autograd.grad(outs, inputs, grads, allow_unused=True)`` without its ``grad_outputs`` check: given
    tensors there, it imports torch.fx's symbolic shapes and sympy (484 modules, ≈ 0.4–0.5 s of CPU, once per
    process: the 1,000-frame refine's first run measured that much slower). The engine call it makes is made
    directly; the grads here have their outputs' shapes and dtypes by construction. (A dot product ⟨o, g⟩ as a new
    graph root would avoid the check too, but its nodes would be numbered by the calling thread's sequence
    counter, and the engine's order, so the rounding, would then depend on the thread.)"""
    run = getattr(getattr(torch.autograd, "graph", None), "_engine_run_backward", None)
    if run is None:  # another torch: the public call
        return torch.autograd.grad(outs, inputs, grads, allow_unused=True)
    return run(outs, grads, False, False, inputs, True, accumulate_grad=False)


class _Halves(torch.autograd.Function):
    """The body on two halves of frames, each with its own graph; the backward pass runs both graphs (in turn or
    in two threads, :func:`.blocktri_split.in_two`) and concatenates the parameters' gradients."""

    @staticmethod
    def forward(ctx, body, betas, h, meta, global_orient, body_pose, transl):
        """``meta`` gets the body output's class and field names (the outputs, in that order)."""
        parts = (global_orient, body_pose, transl)
        T = global_orient.shape[0]

        def half(sl):
            with torch.enable_grad():
                ins = tuple(p[sl].detach().requires_grad_(p.requires_grad) for p in parts)
                return ins, body(*ins, _betas_part(betas, T, sl))

        (ia, oa), (ib, ob) = in_two(lambda: half(slice(0, h)), lambda: half(slice(h, None)))
        ctx.set_materialize_grads(False)  # an output the energy does not use gets no gradient work
        ctx.halves = ((ia, oa), (ib, ob))
        ctx.h = h
        meta["cls"], meta["names"] = type(oa), tuple(f.name for f in fields(oa))
        return tuple(torch.cat((getattr(oa, n).detach(), getattr(ob, n).detach())) for n in meta["names"])

    @staticmethod
    def backward(ctx, *grads):
        (ia, oa), (ib, ob) = ctx.halves
        h = ctx.h
        names = tuple(f.name for f in fields(oa))

        def back(ins, o, sl):
            outs, gs = [], []
            for n, g in zip(names, grads):
                if g is not None and getattr(o, n).requires_grad:
                    outs.append(getattr(o, n))
                    gs.append(g[sl])
            need = [t for t in ins if t.requires_grad]
            if not outs or not need:
                return [None] * len(ins)
            got = iter(_vjp(tuple(outs), tuple(gs), tuple(need)))
            return [next(got) if t.requires_grad else None for t in ins]

        ga, gb = in_two(lambda: back(ia, oa, slice(0, h)), lambda: back(ib, ob, slice(h, None)))
        ctx.halves = None  # the halves' graphs are spent
        out = []
        for x, y, pa, pb in zip(ga, gb, ia, ib):
            if x is None and y is None:
                out.append(None)
            else:
                out.append(torch.cat((torch.zeros_like(pa) if x is None else x,
                                      torch.zeros_like(pb) if y is None else y)))
        return (None, None, None, None, *out)
