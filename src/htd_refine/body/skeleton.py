"""The open default body: SMPL's kinematic tree with open rest proportions.

It consumes SMPL / SMPL-H / SMPL-X body parameters directly (same joint order, parents,
T-pose facing +z with y up, SMPL's composition of rotations), so that real parameters from
GVHMR, TRAM or WHAM drive it without conversion. COCO-17 keypoints and the four foot points
are rigidly attached to joints with rest-frame offsets. Shape is a small linear space over
the rest joints and offsets; its first direction changes stature.

The numbers live in ``assets/skeleton_default.json``, regenerated from the Anny body model
(Apache-2.0 code, CC0 MakeHuman data) by ``scripts/build_skeleton_asset.py``.

Where a real SMPL model gives ``transl`` relative to its own origin, this body reproduces it
with a per-family rest pelvis (:data:`~htd_refine.conventions.FAMILY_REST_PELVIS`): pass
``family="smplx"`` for GVHMR / Human3R parameters and ``family="smpl"`` for TRAM / WHAM.
"""
from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Optional, Union

import torch

from ..conventions import FAMILY_REST_PELVIS, SMPL_PARENTS, check_family
from .base import BodyModel, BodyOutput, attached_points, broadcast_betas, forward_kinematics, split_pose

DEFAULT_ASSET = "skeleton_default.json"


def load_asset(path: Union[str, Path, None] = None) -> dict:
    """Read a skeleton asset (JSON of plain numbers); ``None`` = the one shipped in the package."""
    if path is None:
        text = resources.files("htd_refine.body").joinpath("assets", DEFAULT_ASSET).read_text()
        where = DEFAULT_ASSET
    else:
        text, where = Path(path).read_text(), str(path)
    asset = json.loads(text)
    for key in ("joints_rest", "coco17_parent", "coco17_offset", "feet_parent", "feet_offset"):
        if key not in asset:
            raise ValueError(f"{where}: skeleton asset lacks field {key!r}")
    return asset


class SkeletonBody(BodyModel):
    """Open SMPL-compatible skeleton body.

    Args:
        family: whose ``transl`` convention to follow: ``"smpl"``, ``"smplh"``, ``"smplx"`` or
            ``"none"`` (pelvis at the origin).
        asset: path of an asset JSON, default the shipped one.
        dtype, device: of the buffers.
    """

    def __init__(self, family: str = "smpl", asset=None, dtype=torch.float32, device=None):
        super().__init__()
        self.family = check_family(family)
        a = load_asset(asset)
        kw = dict(dtype=dtype, device=device)
        joints = torch.tensor(a["joints_rest"], **kw)  # relative to the pelvis
        if joints.shape != (24, 3):
            raise ValueError(f"skeleton asset joints_rest must be (24,3), got {tuple(joints.shape)}")
        self.parents = SMPL_PARENTS
        self.num_joints = 24
        shape = a.get("shape", {})
        dirs_j = torch.tensor(shape.get("joints_dirs", []), **kw).reshape(-1, 24, 3)
        self.num_betas = dirs_j.shape[0]
        self.shape_names = tuple(shape.get("names", [f"shape{i}" for i in range(self.num_betas)]))
        self.register_buffer("joints_rest", joints)
        self.register_buffer("pelvis_origin", torch.tensor(FAMILY_REST_PELVIS[self.family], **kw))
        self.register_buffer("coco17_parent", torch.tensor(a["coco17_parent"], dtype=torch.long, device=device))
        self.register_buffer("coco17_offset", torch.tensor(a["coco17_offset"], **kw))
        self.register_buffer("feet_parent", torch.tensor(a["feet_parent"], dtype=torch.long, device=device))
        self.register_buffer("feet_offset", torch.tensor(a["feet_offset"], **kw))
        self.register_buffer("joints_dirs", dirs_j)
        self.register_buffer("coco17_dirs", torch.tensor(shape.get("coco17_dirs", []), **kw).reshape(-1, 17, 3))
        self.register_buffer("feet_dirs", torch.tensor(shape.get("feet_dirs", []), **kw).reshape(-1, 4, 3))
        self.source = a.get("source", "")

    def _shaped(self, betas: Optional[torch.Tensor], T: int):
        """Rest joints relative to the model origin and keypoint offsets for each frame's shape."""
        if self.num_betas == 0 or betas is None:
            joints = self.joints_rest + self.pelvis_origin - self.joints_rest[0]
            return joints, self.coco17_offset, self.feet_offset
        b = broadcast_betas(betas, T, self.num_betas, self.joints_rest)
        joints = self.joints_rest + torch.einsum("ts,sjc->tjc", b, self.joints_dirs)
        joints = joints - joints[:, :1] + self.pelvis_origin
        coco = self.coco17_offset + torch.einsum("ts,sjc->tjc", b, self.coco17_dirs)
        feet = self.feet_offset + torch.einsum("ts,sjc->tjc", b, self.feet_dirs)
        return joints, coco, feet

    def rest_joints(self, betas: Optional[torch.Tensor] = None) -> torch.Tensor:
        joints, _, _ = self._shaped(None if betas is None else torch.as_tensor(betas).reshape(1, -1), 1)
        return joints.reshape(24, 3)

    def forward(self, global_orient, body_pose, transl, betas=None) -> BodyOutput:
        T = global_orient.shape[0]
        rotvecs = torch.cat((global_orient[:, None], split_pose(body_pose, 23)), dim=1)
        joints_rest, coco_off, feet_off = self._shaped(betas, T)
        root = (joints_rest[:, 0] if joints_rest.dim() == 3 else joints_rest[0]) + transl
        rotmats, joints = forward_kinematics(rotvecs, joints_rest, self.parents, root)
        coco = attached_points(rotmats, joints, self.coco17_parent, coco_off)
        feet = attached_points(rotmats, joints, self.feet_parent, feet_off)
        return BodyOutput(joints=joints, coco17=coco, feet=feet, rotmats=rotmats)
