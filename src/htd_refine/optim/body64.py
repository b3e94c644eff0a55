"""The float64 copy of a body that the LM solves run in (:func:`as_float64_body`), made once per body.

A stream solves two LM problems per window (the refinement and the contact IK) with the same float32 body, and
``copy.deepcopy(body).to(float64)`` on each was about 2 % of a stream's CPU (issue 22 round 6). The copy is kept
per body (weakly: it goes with the body) and made again when any of the body's parameters or buffers changed
(storage, in-place version counter, dtype, shape), so it always equals a fresh copy.
"""
from __future__ import annotations

import copy
import weakref

import torch

#: float32 body -> (its tensors' state, its float64 copy)
_F64_BODIES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _tensor_state(body) -> tuple:
    """What an in-place change of the body's parameters or buffers changes (storage, version counter, shape)."""
    return tuple((k, t.data_ptr(), t._version, t.dtype, tuple(t.shape))
                 for k, t in body.state_dict(keep_vars=True).items())


def as_float64_body(body):
    """The body itself if already float64, else a float64 copy (the solve needs float64), made once per body and
    made again if any of its tensors changed since (the same values as a fresh ``deepcopy(body).to(float64)``)."""
    if body.dtype == torch.float64:
        return body
    state = _tensor_state(body)
    hit = _F64_BODIES.get(body)
    if hit is not None and hit[0] == state:
        return hit[1]
    copy64 = copy.deepcopy(body).to(dtype=torch.float64)
    _F64_BODIES[body] = (state, copy64)
    return copy64
