"""The body-model interface that every stage uses.

A body maps SMPL-style parameters of a sequence of T frames to 3D points in the frame of
its inputs (world or camera, whatever ``global_orient``/``transl`` are expressed in):

* ``global_orient (T,3)`` axis-angle of the root (pelvis), radians;
* ``body_pose (T,63)`` (SMPL-X / SMPL-H: joints 1..21) or ``(T,69)`` (SMPL: joints 1..23);
* ``transl (T,3)`` translation of the model origin in metres (not of the pelvis: see
  :data:`htd_refine.conventions.FAMILY_REST_PELVIS`);
* ``betas`` shape coefficients of that body, ``(S,)``, ``(1,S)`` or ``(T,S)``; ``None`` = mean shape.

Forward kinematics follow SMPL: ``G_0 = [R(global_orient) | J_0 + transl]``,
``G_j = G_parent(j) · [R(θ_j) | J_j − J_parent(j)]`` with rest joints ``J`` of the shaped body.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

import torch
from torch import nn

from ..conventions import tree_levels
from ..core import rotations as roma  # roma's two conversions without torch._dynamo


@dataclass
class BodyOutput:
    """Points of a posed body, metres, in the frame of the parameters.

    joints: (T, J, 3) skeleton joints in SMPL order (J = 24 for SMPL and the open body,
        22 for SMPL-H / SMPL-X body joints).
    coco17: (T, 17, 3) COCO-17 keypoints (:data:`~htd_refine.conventions.COCO17_NAMES`).
    feet: (T, 4, 3) left toe, left heel, right toe, right heel.
    rotmats: (T, J, 3, 3) global rotation of each joint's frame.
    """

    joints: torch.Tensor
    coco17: torch.Tensor
    feet: torch.Tensor
    rotmats: torch.Tensor

    def to_numpy(self) -> dict:
        return {f.name: getattr(self, f.name).detach().cpu().numpy() for f in fields(self)}


def split_pose(body_pose: torch.Tensor, n_posed: int) -> torch.Tensor:
    """Body pose (T, 63|69) → local rotation vectors (T, n_posed, 3); missing joints are identity."""
    T, D = body_pose.shape
    if D % 3 or D // 3 > 23:
        raise ValueError(f"body_pose must be (T,63) or (T,69), got {tuple(body_pose.shape)}")
    pose = body_pose.reshape(T, D // 3, 3)
    if pose.shape[1] < n_posed:
        pad = pose.new_zeros(T, n_posed - pose.shape[1], 3)
        pose = torch.cat((pose, pad), dim=1)
    return pose[:, :n_posed]


def broadcast_betas(betas: Optional[torch.Tensor], T: int, num_betas: int, like: torch.Tensor) -> torch.Tensor:
    """Shape coefficients in any accepted layout → (T, num_betas); extra entries beyond num_betas are an error."""
    if betas is None:
        return like.new_zeros(T, num_betas)
    betas = torch.as_tensor(betas, dtype=like.dtype, device=like.device)
    if betas.dim() == 1:
        betas = betas[None]
    if betas.shape[-1] > num_betas:
        raise ValueError(f"this body has {num_betas} shape coefficients, got {betas.shape[-1]}")
    if betas.shape[-1] < num_betas:
        betas = torch.cat((betas, betas.new_zeros(betas.shape[0], num_betas - betas.shape[-1])), dim=-1)
    return betas.expand(T, num_betas)


_TREE_INDEX: dict = {}


def _tree_index(parents: tuple, device) -> tuple:
    """(parent index (J,) with the root's as 0, [(level's joints, their index tensor), ...]) of a tree on a
    device, made once: a body's forward pass is called hundreds of times per solve (issue 22)."""
    key = (parents, str(device))
    if key not in _TREE_INDEX:
        par = torch.tensor([max(p, 0) for p in parents], device=device)
        _TREE_INDEX[key] = (par, [(lv, torch.tensor(lv, device=device)) for lv in tree_levels(parents)])
    return _TREE_INDEX[key]


def forward_kinematics(
    rotvecs: torch.Tensor, rest_joints: torch.Tensor, parents: tuple[int, ...], root_position: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """SMPL-style forward kinematics, batched over frames and over the joints of each tree level.

    rotvecs: (T, J, 3) local axis-angle, joint 0 = global orientation.
    rest_joints: (T, J, 3) or (J, 3) rest joint positions.
    root_position: (T, 3) position of joint 0.
    Returns global rotations (T, J, 3, 3) and joint positions (T, J, 3).
    """
    T, J, _ = rotvecs.shape
    local = roma.rotvec_to_rotmat(rotvecs.reshape(-1, 3)).reshape(T, J, 3, 3)
    if rest_joints.dim() == 2:
        rest_joints = rest_joints.expand(T, J, 3)
    par, levels = _tree_index(tuple(parents), rotvecs.device)
    bones = rest_joints - rest_joints[:, par]  # (T,J,3); row 0 is unused
    rots: list[Optional[torch.Tensor]] = [None] * J
    pos: list[Optional[torch.Tensor]] = [None] * J
    rots[0], pos[0] = local[:, 0], root_position
    for level, idx in levels[1:]:
        p_idx = [parents[j] for j in level]
        R_par = torch.stack([rots[p] for p in p_idx], dim=1)  # (T,n,3,3)
        x_par = torch.stack([pos[p] for p in p_idx], dim=1)
        R = R_par @ local[:, idx]
        x = x_par + (R_par @ bones[:, idx, :, None])[..., 0]
        for k, j in enumerate(level):
            rots[j], pos[j] = R[:, k], x[:, k]
    return torch.stack(rots, dim=1), torch.stack(pos, dim=1)


def attached_points(
    rotmats: torch.Tensor, joints: torch.Tensor, parent: torch.Tensor, offset: torch.Tensor
) -> torch.Tensor:
    """Points rigidly attached to joints: ``x = R_parent · offset + J_parent``.

    rotmats (T,J,3,3), joints (T,J,3), parent (N,) long, offset (N,3) or (T,N,3) in the rest frame.
    """
    R = rotmats[:, parent]
    if offset.dim() == 2:
        offset = offset.expand(R.shape[0], *offset.shape)
    return joints[:, parent] + (R @ offset[..., None])[..., 0]


class BodyModel(nn.Module):
    """Base class of the bodies. Subclasses implement :meth:`forward` and :meth:`rest_joints`."""

    family: str = "smpl"
    num_joints: int = 24
    num_betas: int = 0
    parents: tuple[int, ...] = ()

    def forward(self, global_orient, body_pose, transl, betas=None) -> BodyOutput:  # pragma: no cover
        raise NotImplementedError

    def rest_joints(self, betas: Optional[torch.Tensor] = None) -> torch.Tensor:  # pragma: no cover
        """Rest joints (J, 3) in metres relative to the model origin, for one shape (S,) or the mean."""
        raise NotImplementedError

    def rest_pelvis(self, betas: Optional[torch.Tensor] = None) -> torch.Tensor:
        """J_0: rest pelvis relative to the model origin (3,), metres. Needed to move ``transl`` between frames."""
        return self.rest_joints(betas)[0]

    @property
    def device(self) -> torch.device:
        for b in self.buffers():
            return b.device
        return torch.device("cpu")

    @property
    def dtype(self) -> torch.dtype:
        for b in self.buffers():
            return b.dtype
        return torch.float32
