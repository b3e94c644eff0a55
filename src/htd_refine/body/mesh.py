"""Skinned body surfaces: the open body's mesh (shipped) or the user's SMPL-family mesh.

The open mesh (``assets/body_mesh_default.npz``, built from Anny by ``scripts/build_body_mesh.py``;
Apache-2.0 code, CC0 MakeHuman data, see ``assets/BODY_MESH_LICENSE.md``) holds, for a few thousand
vertices: the rest positions in the skeleton's T-pose relative to the pelvis, faces (outward,
counter-clockwise), linear-blend-skinning weights on SMPL's 24 joints (4 per vertex, summing to 1)
and one displacement field per shape coefficient β of :class:`~htd_refine.body.skeleton.SkeletonBody`.

:func:`skinned_mesh` gives the rest mesh of a body for one shape; with an
:class:`~htd_refine.body.smpl.SMPLBody` it is that model's own template, shape directions and
weights (the 4 largest, renormalised; no pose correctives), so files made with SMPL files carry
the SMPL surface. :func:`skin` poses it from a :class:`~htd_refine.body.base.BodyOutput`.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from types import SimpleNamespace
from typing import Optional

import numpy as np

from .betas import betas_apply

DEFAULT_MESH = "body_mesh_default.npz"
SKELETON_ASSET = "skeleton_default.json"  # the open skeleton's (body/skeleton.py's DEFAULT_ASSET)
MAX_INFLUENCES = 4


@dataclass
class SkinnedMesh:
    """A rest mesh bound to a skeleton (metres, the body's rest frame: y up, facing +z).

    vertices (V,3) in the same frame as ``rest_joints`` (the body's model origin); faces (F,3);
    joint_indices (V,4), joint_weights (V,4) summing to 1; rest_joints (J,3); parents (J,).
    """

    vertices: np.ndarray
    faces: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    rest_joints: np.ndarray
    parents: tuple
    source: str = ""

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)


def load_mesh_asset(path=None) -> dict:
    """The shipped open mesh asset (or ``path``) as a dict of arrays."""
    if path is None:
        with resources.files("htd_refine.body").joinpath("assets", DEFAULT_MESH).open("rb") as f:
            z = np.load(f, allow_pickle=False)
            return {k: z[k] for k in z.files}
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _top_k(W: np.ndarray, k: int = MAX_INFLUENCES):
    idx = np.argsort(-W, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(W, idx, 1)
    return idx, w / w.sum(1, keepdims=True)


def _betas_for(body, betas) -> Optional[np.ndarray]:
    """The betas of :func:`~htd_refine.body.betas.betas_apply` (the rule of :func:`htd_refine.body.pose_sequence`)
    as (S,) float64 (the first row of (T, S)), else None: betas of more coefficients than the body has are ignored."""
    if betas is None or not getattr(body, "num_betas", 0):
        return None
    b = np.asarray(betas, np.float64).reshape(-1, np.shape(betas)[-1])[0]
    return b if betas_apply(body, b) else None


def has_mesh(body) -> bool:
    """Whether :func:`skinned_mesh` can give this body a surface."""
    from .skeleton import SkeletonBody
    from .smpl import SMPLBody

    return isinstance(body, (SkeletonBody, SMPLBody))


def open_rest_joints(family: str = "smpl", betas=None) -> np.ndarray:
    """(24,3) float64 rest joints (m, model origin) of the shipped open skeleton for ``family`` and shape
    ``betas``: :meth:`SkeletonBody(family).rest_joints(betas) <htd_refine.body.skeleton.SkeletonBody.rest_joints>`
    in numpy, so that ``export --to glb`` needs no torch (tests/test_export_no_torch.py compares the two)."""
    import json

    from ..conventions import FAMILY_REST_PELVIS, check_family

    a = json.loads(resources.files("htd_refine.body").joinpath("assets", SKELETON_ASSET).read_text())
    joints = np.asarray(a["joints_rest"], np.float64).reshape(24, 3)
    dirs = np.asarray(a.get("shape", {}).get("joints_dirs", []), np.float64).reshape(-1, 24, 3)
    b = _betas_for(SimpleNamespace(num_betas=len(dirs)), betas)
    if b is not None:
        joints = joints + np.einsum("s,sjc->jc", b, dirs[:len(b)])
    return joints - joints[0] + np.asarray(FAMILY_REST_PELVIS[check_family(family)], np.float64)


def _open_mesh(rest: np.ndarray, b: Optional[np.ndarray], parents, a: dict) -> SkinnedMesh:
    """The open mesh asset ``a`` (:func:`load_mesh_asset`) for rest joints ``rest`` and applicable betas ``b``."""
    v = a["vertices"].astype(np.float64)
    if b is not None:
        v = v + np.einsum("s,svc->vc", b, a["shape_dirs"][:len(b)].astype(np.float64))
    v = v + rest[0]  # asset vertices are relative to the pelvis, as the skeleton's rest joints
    return SkinnedMesh(v, a["faces"].astype(np.int64), a["joint_indices"].astype(np.int64),
                       a["joint_weights"].astype(np.float64), rest, tuple(parents), str(a["source"]))


def open_skinned_mesh(family: str = "smpl", betas=None) -> SkinnedMesh:
    """:func:`skinned_mesh` of the shipped open body (``SkeletonBody(family)``) without torch (float64)."""
    from ..conventions import SMPL_PARENTS

    a = load_mesh_asset()
    b = _betas_for(SimpleNamespace(num_betas=len(a["shape_dirs"])), betas)
    return _open_mesh(open_rest_joints(family, betas), b, SMPL_PARENTS, a)


def skinned_mesh(body, betas=None, asset=None) -> SkinnedMesh:
    """Rest mesh of ``body`` for shape ``betas`` (the sequence's; ignored where the body has fewer coefficients)."""
    import torch

    from .skeleton import SkeletonBody
    from .smpl import SMPLBody

    b = _betas_for(body, betas)
    bt = None if b is None else torch.as_tensor(b, dtype=body.dtype)
    rest = body.rest_joints(bt).detach().cpu().double().numpy()
    if isinstance(body, SkeletonBody):
        return _open_mesh(rest, b, body.parents, load_mesh_asset(asset))
    if isinstance(body, SMPLBody):
        v = body.v_template.detach().cpu().double().numpy()
        if b is not None:
            sd = body.shapedirs.detach().cpu().double().numpy()[:len(b)]
            v = v + (b @ sd).reshape(-1, 3)
        idx, w = _top_k(body.lbs_weights.detach().cpu().double().numpy())
        return SkinnedMesh(v, body.faces.cpu().numpy().astype(np.int64), idx, w, rest, tuple(body.parents),
                           f"SMPL-family model {body.model_path}")
    raise ValueError(f"{type(body).__name__} has no surface mesh (the open skeleton body and SMPL/SMPL-H/SMPL-X do)")


def skin(mesh: SkinnedMesh, rotmats, joints) -> np.ndarray:
    """Posed vertices (T,V,3): linear blend skinning with the global joint rotations (T,J,3,3) and
    positions (T,J,3) of a :class:`~htd_refine.body.base.BodyOutput` (numpy or torch)."""
    R = np.asarray(rotmats.detach().cpu() if hasattr(rotmats, "detach") else rotmats, np.float64)
    x = np.asarray(joints.detach().cpu() if hasattr(joints, "detach") else joints, np.float64)
    t = x - np.einsum("tjab,jb->tja", R, mesh.rest_joints[: R.shape[1]])
    out = np.zeros((R.shape[0], mesh.num_vertices, 3))
    for k in range(mesh.joint_indices.shape[1]):
        j = mesh.joint_indices[:, k]
        w = mesh.joint_weights[:, k][None, :, None]
        out += w * (np.einsum("tvab,vb->tva", R[:, j], mesh.vertices) + t[:, j])
    return out


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V,3) of (V,3) vertices."""
    v = np.asarray(vertices, np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, faces[:, c], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
