"""When a sequence's shape coefficients apply to a body: the one rule, and the rest pelvis it gives.

A sequence's ``betas`` are the coefficients of its own family's model. They apply to a body
whose shape space has at least as many coefficients (missing ones are zero); more
coefficients than the body has mean the betas belong to another model, and the body's mean
shape is used. The open :class:`~htd_refine.body.skeleton.SkeletonBody` has a shape space of
its own (6 coefficients, not SMPL's betas): where the betas come from an HMR file (readers,
writers, BVH export) they are never its coefficients, so those callers pass
``open_shape_space=False``; the optimizer, forward kinematics of a sequence and the mesh use
them for any body whose space is large enough (an htd-refine estimate for the open body).
"""
from __future__ import annotations

import numpy as np


def betas_apply(body, betas, *, open_shape_space: bool = True) -> bool:
    """Whether ``betas`` (an (S,) array or tensor) are coefficients of ``body``'s shape space.

    True when betas are given, the body has a shape space (``num_betas`` > 0) with at least S
    coefficients (S counts every entry) and, with ``open_shape_space=False``, the body is not
    the open skeleton.
    """
    if betas is None or not getattr(body, "num_betas", 0):
        return False
    if not open_shape_space:
        from .skeleton import SkeletonBody

        if isinstance(body, SkeletonBody):
            return False
    n = betas.numel() if hasattr(betas, "numel") else np.size(betas)
    return n <= body.num_betas


def rest_pelvis(body, betas=None) -> np.ndarray:
    """J0 (3,) float64 metres of ``body``: the rest pelvis relative to the model origin.

    ``betas`` (a sequence's, from its HMR file) are used only when :func:`betas_apply` with
    ``open_shape_space=False``; else the body's mean shape (for the open skeleton: its family's
    mean pelvis).
    """
    b = None
    if betas_apply(body, betas, open_shape_space=False):
        import torch

        b = torch.as_tensor(np.asarray(betas, np.float32).reshape(-1), dtype=body.dtype, device=body.device)
    return body.rest_pelvis(b).detach().cpu().double().numpy().reshape(3)
