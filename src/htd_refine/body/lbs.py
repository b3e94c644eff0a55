"""Linear blend skinning of the SMPL family (written here from the SMPL paper's formulation).

* shape:   ``v_shaped = v_template + shapedirs · β``;  ``J = J_regressor · v_shaped``
  (linear in β, so ``J = J_template + J_shapedirs · β`` is precomputed);
* pose:    ``v_posed = v_shaped + posedirs · vec(R_j − I), j = 1..J−1`` (local rotations);
* skin:    ``v = Σ_j w_vj · (R_j^glob (v_posed − J_j) + x_j)`` with the forward kinematics
  of :func:`~htd_refine.body.base.forward_kinematics`, root at ``J_0 + transl``.

Pure functions on tensors; :class:`~htd_refine.body.smpl.SMPLBody` holds the arrays they use.
Metres, rotations as (…,3,3) matrices.
"""
from __future__ import annotations

from typing import Sequence

import torch

from ..conventions import tree_levels

__all__ = ["fk_levels", "fk_rotmats", "skin_vertices", "skinning_transforms"]


def fk_levels(parents: Sequence[int]) -> list[tuple[list[int], list[int]]]:
    """(joints, their parents) per depth of the tree, root level excluded."""
    return [(lvl, [parents[j] for j in lvl]) for lvl in tree_levels(parents)[1:]]


def fk_rotmats(local: torch.Tensor, rest: torch.Tensor, levels, root_position: torch.Tensor):
    """SMPL forward kinematics from local rotation matrices (T,n,3,3).

    Same maths as :func:`~htd_refine.body.base.forward_kinematics`, which takes rotation
    vectors; SMPL needs the local matrices for its pose blend shapes as well, so they are
    converted once. Per-joint tensors are kept in lists (unbind/stack) so that autograd
    never scatters into full-size zero tensors.
    """
    T, n = local.shape[:2]
    if rest.dim() == 2:
        rest = rest.expand(T, n, 3)
    L = local.unbind(1)
    Jr = rest.unbind(1)
    rots: list = [None] * n
    pos: list = [None] * n
    rots[0], pos[0] = L[0], root_position
    for joints, pars in levels:
        R_par = torch.stack([rots[p] for p in pars], dim=1)
        x_par = torch.stack([pos[p] for p in pars], dim=1)
        loc = torch.stack([L[j] for j in joints], dim=1)
        bone = torch.stack([Jr[j] - Jr[p] for j, p in zip(joints, pars)], dim=1)
        R = R_par @ loc
        x = x_par + (R_par @ bone[..., None])[..., 0]
        for j, Rj, xj in zip(joints, R.unbind(1), x.unbind(1)):
            rots[j], pos[j] = Rj, xj
    return torch.stack(rots, dim=1), torch.stack(pos, dim=1)


def skinning_transforms(local: torch.Tensor, J_rest: torch.Tensor, levels, transl: torch.Tensor):
    """Posing of local rotations (T,n,3,3) about rest joints ``J_rest`` ((n,3) or (T,n,3), model origin).

    Returns global rotations (T,n,3,3), joints (T,n,3) (root at ``J_0 + transl``), pose-blend-shape
    features (T,(n-1)·9) and skinning transforms (T,n,12), ``A_j = [R_j | x_j − R_j J_j]`` flattened.
    """
    T, n = local.shape[:2]
    rotmats, joints = fk_rotmats(local, J_rest, levels, J_rest[..., 0, :] + transl)
    eye = torch.eye(3, dtype=local.dtype, device=local.device)
    pose_feature = (local[:, 1:] - eye).reshape(T, (n - 1) * 9)
    # Skinning transforms A_j = [R_j | x_j − R_j J_j], flattened to 12 numbers per joint.
    t = joints - (rotmats @ J_rest[..., None])[..., 0]
    A = torch.cat((rotmats.reshape(T, n, 9), t), dim=-1)
    return rotmats, joints, pose_feature, A


def skin_vertices(template, shapedirs, posedirs, weights, b, pose_feature, A):
    """LBS of the vertices whose template (N,3), shape dirs (S,N·3), pose dirs (P,N·3) and weights (N,n) are
    given, for shapes ``b`` (B,S) or None and :func:`skinning_transforms`' features and transforms → (T, N, 3)."""
    T, N = A.shape[0], template.shape[0]
    v = template if b is None else template + (b @ shapedirs).view(-1, N, 3)
    v = v + (pose_feature @ posedirs).view(T, N, 3)
    Av = torch.einsum("vj,tjk->tvk", weights, A)
    R = Av[..., :9].reshape(T, N, 3, 3)
    return (R @ v[..., None])[..., 0] + Av[..., 9:]
