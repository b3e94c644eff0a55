"""Per-frame Jacobians of a body's points with respect to that frame's parameters.

The body forward is per frame: frame t's points depend only on frame t's
``x_t = [θ_t (D), Γ_t (3), τ_t (3)]`` (D = ``body_pose`` width, 69 or 63), so the Jacobian
of all frames is T blocks of (points·3) × (D+6). :func:`point_jacobians` returns them for
the points the solver needs, in this order: COCO-17 (17), the skeleton joints (J = 24 or 22),
the four foot points.

* :class:`~htd_refine.body.skeleton.SkeletonBody`: analytic. Every point is rigidly attached
  to a joint a(p); rotating joint k (an ancestor of a(p) or a(p) itself) by dθ turns the
  subtree about the joint's position x_k with the world angular velocity
  ``ω = G_parent(k) J_l(θ_k) dθ`` (J_l: left Jacobian of SO(3), since the local rotation
  composes as ``G_k = G_parent(k) exp([θ_k]×)``), so ``∂p/∂θ_k = [ω_c × (p − x_k)]_c``; and
  ``∂p/∂τ = I``. One batched pass, no autograd.
* any other body (SMPL family): ``torch.func.vmap(jacfwd(...))`` over frames, in chunks.
"""
from __future__ import annotations

from typing import Optional

import torch

from ..body.base import split_pose

#: frames per chunk of the autograd (torch.func) path; bounds its memory.
FUNC_CHUNK = 256


def skew_left_jacobian(phi: torch.Tensor) -> torch.Tensor:
    """Left Jacobian of SO(3) for rotation vectors (..., 3) → (..., 3, 3).

    ``exp([φ + dφ]×) ≈ exp([J_l(φ) dφ]×) exp([φ]×)``; ``J_l = I + a [φ]× + b [φ]×²`` with
    ``a = (1 − cos θ)/θ²``, ``b = (θ − sin θ)/θ³`` (series below 1e-3 rad, where the closed forms
    lose precision).
    """
    th2 = (phi * phi).sum(-1, keepdim=True)[..., None]  # (...,1,1)
    th = th2.clamp(min=1e-30).sqrt()
    small = th < 1e-3
    a = torch.where(small, 0.5 - th2 / 24.0, (1 - torch.cos(th)) / th2.clamp(min=1e-30))
    b = torch.where(small, 1.0 / 6.0 - th2 / 120.0, (th - torch.sin(th)) / (th2 * th).clamp(min=1e-30))
    x, y, z = phi.unbind(-1)
    zero = torch.zeros_like(x)
    Kx = torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), -1).reshape(*phi.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=phi.dtype, device=phi.device).expand_as(Kx)
    return eye + a * Kx + b * (Kx @ Kx)


def _skeleton_dependency(body) -> torch.Tensor:
    """(17+J+4, J) 0/1: point p moves when joint k rotates (k ancestor-or-self of p's attachment)."""
    parents = body.parents
    J = len(parents)
    anc = torch.zeros(J, J)
    for j in range(J):
        k = j
        while k >= 0:
            anc[j, k] = 1.0
            k = parents[k]
    attach = [int(a) for a in body.coco17_parent.tolist()] + list(parents) + [int(a) for a in body.feet_parent.tolist()]
    rows = [anc[a] if a >= 0 else torch.zeros(J) for a in attach]
    return torch.stack(rows)


def _skeleton_jacobians(body, x: torch.Tensor, D: int, betas) -> tuple[torch.Tensor, torch.Tensor]:
    T, n = x.shape
    bp, go, tr = x[:, :D], x[:, D:D + 3], x[:, D + 3:D + 6]
    o = body(go, bp, tr, betas)
    pts = torch.cat((o.coco17, o.joints, o.feet), dim=1)  # (T,N,3)
    J = o.joints.shape[1]
    rotvecs = torch.cat((go[:, None], split_pose(bp, J - 1)), dim=1)  # (T,J,3)
    par = torch.tensor([max(p, 0) for p in body.parents], device=x.device)
    Gpar = o.rotmats[:, par].clone()
    Gpar[:, 0] = torch.eye(3, dtype=x.dtype, device=x.device)
    M = Gpar @ skew_left_jacobian(rotvecs)  # (T,J,3,3): column c = world axis of dθ_k,c
    pp, kk, amap, _ = _pairs(body, D, x.device)
    r = pts[:, pp] - o.joints[:, kk]  # (T,P,3) lever arm from the pivot joint
    Mk = M[:, kk]  # (T,P,3,3)
    # ∂p/∂θ_k = −[r]× M_k (column c: M_k[:,c] × r)
    rx, ry, rz = r.unbind(-1)
    zero = torch.zeros_like(rx)
    negskew = torch.stack((zero, rz, -ry, -rz, zero, rx, ry, -rx, zero), -1).reshape(*r.shape[:-1], 3, 3)
    block = negskew @ Mk  # (T,P,3xyz,3c)
    # A is one gather of 3-value rows from the blocks plus a zero and an identity block (∂p/∂τ = I): the
    # same values as zero-filling A and scattering the blocks into it (bit-identical), in one pass over A
    eye = torch.eye(3, dtype=x.dtype, device=x.device).expand(T, 1, 3, 3)
    src = torch.cat((block, block.new_zeros(T, 1, 3, 3), eye), dim=1).reshape(T, -1, 3)
    A = x.new_empty(T, pts.shape[1], 3, n)
    torch.index_select(src, 1, amap, out=A.view(T, -1, 3))
    return pts, A


def _pairs(body, D: int, device) -> tuple:
    """(pp, kk, gather map, support) of a SkeletonBody, cached on it: the (point, joint) pairs where the joint
    moves the point (≈ 1/5 of all pairs), where A's columns read from (:func:`_gather_map`), and the
    (N, D+6) bool structure of A: the columns each point's rows can be nonzero in."""
    J = len(body.parents)
    key = (J, D, str(device))
    cache = body.__dict__.setdefault("_htd_jacobian_map", {})
    if key not in cache:
        npose = min(D, 3 * (J - 1))  # pose columns beyond the body's joints do not move it
        dep = _skeleton_dependency(body)
        pp, kk = torch.nonzero(dep, as_tuple=True)
        keep = (kk == 0) | (3 * kk <= npose)
        pp, kk = pp[keep], kk[keep]
        amap = _gather_map(pp, kk, dep.shape[0], D)
        # a column block is structurally nonzero unless it reads the zero block (slot P, rows 3P..3P+2)
        support = (amap.reshape(dep.shape[0], 3, -1)[:, 0] // 3 != pp.shape[0]).repeat_interleave(3, -1)
        cache[key] = (pp.to(device), kk.to(device), amap.to(device), support.to(device))
    return cache[key]


def point_support(body, D: int, method: str = "auto", device=None) -> Optional[torch.Tensor]:
    """(N, D+6) bool: the columns where the rows of :func:`point_jacobians` can be nonzero (the joints a point
    hangs from, Γ and τ), from the skeleton, not from values; None where the Jacobian is taken as dense
    (torch.func: any body other than a SkeletonBody)."""
    from ..body.skeleton import SkeletonBody

    if method == "func" or (method == "auto" and not isinstance(body, SkeletonBody)):
        return None
    return _pairs(body, D, device if device is not None else body.device)[3]


def _gather_map(pp: torch.Tensor, kk: torch.Tensor, N: int, D: int) -> torch.Tensor:
    """(N·3·n/3,) long: the row of the blocks ``[block_0 .. block_{P−1}, 0, I]`` (P+2 blocks of 3 rows xyz ×
    3 columns) that each 3 columns of A[t] (N points × 3 xyz × n/3 column blocks) copy, in
    :func:`_skeleton_jacobians`.

    Column block of pair (p, k): ``θ_k`` (columns 3(k−1)..) for k ≥ 1, ``Γ`` (D..D+2) for the root; ``τ``
    (D+3..D+5) is I for every point; the rest are zero."""
    n = D + 6
    if n % 3:
        raise ValueError(f"body_pose width must be a multiple of 3, got {D}")
    P = pp.shape[0]
    slot = torch.full((N, n // 3), P, dtype=torch.long)  # the zero block
    slot[pp, torch.where(kk == 0, torch.full_like(kk, D // 3), kk - 1)] = torch.arange(P)
    slot[:, (D + 3) // 3] = P + 1  # the identity block
    # A[p, i, 3j:3j+3] = blocks[slot[p, j], i, :], row slot·3 + i of the (·, 3) view
    return (slot[:, None, :] * 3 + torch.arange(3)[None, :, None]).reshape(-1)


def _func_jacobians(body, x: torch.Tensor, D: int, betas) -> tuple[torch.Tensor, torch.Tensor]:
    from torch.func import jacfwd, vmap

    one_shape = betas is None or torch.as_tensor(betas).dim() == 1 or torch.as_tensor(betas).shape[0] == 1

    def points(xt, bt):
        o = body(xt[None, D:D + 3], xt[None, :D], xt[None, D + 3:D + 6], bt)
        p = torch.cat((o.coco17, o.joints, o.feet), dim=1)[0]
        return p, p

    pts, jac = [], []
    for s in range(0, x.shape[0], FUNC_CHUNK):
        xs = x[s:s + FUNC_CHUNK]
        if one_shape:
            A, P = vmap(jacfwd(points, has_aux=True), in_dims=(0, None))(xs, betas)
        else:
            A, P = vmap(jacfwd(points, has_aux=True))(xs, betas[s:s + FUNC_CHUNK])
        pts.append(P)
        jac.append(A)
    return torch.cat(pts), torch.cat(jac)


def point_jacobians(
    body, x: torch.Tensor, D: int, betas=None, method: str = "auto"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Points (T,N,3) and their per-frame Jacobians (T,N,3,n), N = 17 + J + 4, n = D + 6.

    x (T,n) = ``[body_pose (D), global_orient (3), transl (3)]`` per frame, in the body's
    frame (world). ``method``: "auto" (analytic for SkeletonBody, else torch.func),
    "analytic", "func".
    """
    from ..body.skeleton import SkeletonBody

    if method == "auto":
        method = "analytic" if isinstance(body, SkeletonBody) else "func"
    if method == "analytic":
        return _skeleton_jacobians(body, x, D, betas)
    if method == "func":
        return _func_jacobians(body, x, D, betas)
    raise ValueError(f"jacobian method must be auto, analytic or func, got {method!r}")
