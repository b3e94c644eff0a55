"""A user-given stature: the subject's standing height (m) fixes the body's size, the keypoints the rest.

What an animator or a lab has is the subject's height. From 2D keypoints alone a body placed too near and a
small subject look the same (:mod:`htd_refine.optim.shape`): the size is the one thing they measure only
through the init's depth. Given the height, :func:`estimate_with_height`

* sets the body's ``stature`` coefficient (its first shape direction) so that the rest mesh's standing
  height, top of the head to the soles (:func:`standing_height`, T-pose, y up), is the given one;
* fits the other shape directions to the 2D bone-length factors (as :func:`~htd_refine.optim.shape.estimate_shape`)
  divided by a free uniform factor, the init's depth error, which the known size now separates from the
  proportions (recorded as ``depth_factor``).

No dead band and no bounds apply: the user's figure is taken as given within
:data:`htd_refine.core.stature.HEIGHT_RANGE_M`.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch

from ..core.stature import check_height


def standing_height(body, betas=None) -> float:
    """Standing height (m) of ``body``'s rest mesh for shape ``betas``: top of the head to the soles (y extent)."""
    from ..body.mesh import skinned_mesh

    y = skinned_mesh(body, None if betas is None else np.asarray(betas, np.float32)).vertices[:, 1]
    return float(y.max() - y.min())


def betas_for_height(body, height_m: float, rest: Optional[np.ndarray] = None, span: float = 8.0) -> np.ndarray:
    """(S,) float32 shape coefficients: ``rest`` (default zeros) with the stature coefficient (index 0) set by
    bisection so that :func:`standing_height` is ``height_m``; ValueError where the shape space cannot reach it."""
    b = np.zeros(int(body.num_betas), np.float64) if rest is None else np.asarray(rest, np.float64).reshape(-1).copy()

    def h(s):
        b[0] = s
        return standing_height(body, b.astype(np.float32))

    lo, hi = -span, span
    if not (h(lo) <= height_m <= h(hi)):
        raise ValueError(f"a standing height of {height_m:.3f} m is outside what the body's shape space reaches "
                         f"({h(lo):.2f}-{h(hi):.2f} m)")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if h(mid) < height_m else (lo, mid)
    b[0] = 0.5 * (lo + hi)
    return b.astype(np.float32)


def _fit_rest(body, target: torch.Tensor, used: list, beta0: float, prior: float, robust: float,
              reweights: int = 3) -> tuple[torch.Tensor, float]:
    """Non-stature coefficients (S-1,) and the log depth factor fitted to ``target`` bone lengths (m) with the
    stature coefficient held at ``beta0`` (Cauchy-reweighted like :func:`htd_refine.optim.shape._fit_betas`)."""
    from .shape_bones import _bone_lengths, _rest_coco

    f64 = torch.float64
    S = int(body.num_betas)
    w = torch.ones(len(used), dtype=f64)
    r0, u0 = torch.zeros(S - 1, dtype=f64), torch.zeros(1, dtype=f64)
    b0 = torch.tensor([beta0], dtype=f64)
    for _ in range(1 + (reweights if robust > 0 else 0)):
        r, u = r0.clone().requires_grad_(True), u0.clone().requires_grad_(True)
        opt = torch.optim.LBFGS([r, u], lr=1.0, max_iter=100, tolerance_grad=1e-10, tolerance_change=1e-12,
                                line_search_fn="strong_wolfe")

        def lengths(rr, uu):
            return _bone_lengths(_rest_coco(body, torch.cat((b0, rr)).to(body.dtype))).to(f64)[used] * torch.exp(uu)

        def closure():
            opt.zero_grad()
            loss = (w * (lengths(r, u) / target - 1.0) ** 2).sum() / w.sum() + prior * (r**2).sum()
            loss.backward()
            return loss

        opt.step(closure)
        r0, u0 = r.detach(), u.detach()
        if robust > 0:
            with torch.no_grad():
                e = lengths(r0, u0) / target - 1.0
            w = 1.0 / (1.0 + (e / robust) ** 2)
    return r0, float(u0)


def estimate_with_height(seq, body, res, height_m: float, factors: dict, used: list, prior: float, robust: float,
                         min_bones: int):
    """Fill ``res`` (:class:`~htd_refine.optim.shape.ShapeEstimate`) for a given standing height (module
    docstring); with fewer than ``min_bones`` bones measured the other directions stay at the mean."""
    from .shape_bones import _bone_lengths, _bone_targets, _rest_coco

    h = check_height(height_m)
    res.height_m = h
    b = betas_for_height(body, h)
    target, L0 = _bone_targets(body, factors, used)
    if len(used) >= min_bones:
        for _ in range(2):  # the other directions move the height a little: set the stature again, refit
            r, u = _fit_rest(body, target, used, float(b[0]), prior, robust)
            b = betas_for_height(body, h, np.concatenate(([b[0]], r.numpy())))
        res.depth_factor = float(np.exp(u))  # the 2D factors' uniform part: the init's depth / the true one, not size
        note = f"the other shape directions from {len(used)} bones"
    else:
        note = f"the other shape directions at the mean ({len(used)} bones measured, need {min_bones})"
    with torch.no_grad():
        L = _bone_lengths(_rest_coco(body, torch.as_tensor(b).to(body.dtype))).to(torch.float64)
    res.stature = float((L / L0).mean())
    res.betas = b
    res.reason = f"stature fixed to the given height {h:.3f} m; {note}"
    return res


__all__ = ["standing_height", "betas_for_height", "estimate_with_height"]
