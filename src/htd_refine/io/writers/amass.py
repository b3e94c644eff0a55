"""AMASS-style npz, the motion format the Blender SMPL-X add-on and aitviewer open.

Fields: ``poses (T,D)`` axis-angle, ``trans (T,3)`` metres, ``betas (S,)``,
``mocap_framerate`` and ``mocap_frame_rate`` (the SMPL-H and SMPL-X AMASS releases use one
name each; both are written), ``gender`` ("neutral"), ``surface_model_type``.
``D`` follows the layout of the model type, unused joints zero:

=========  ====  ==========================================================
model      D     layout
=========  ====  ==========================================================
smpl       72    root, 23 body joints
smplh      156   root, 21 body joints, 15 + 15 hand joints
smplx      165   root, 21 body joints, jaw, left eye, right eye, 15 + 15 hand joints
=========  ====  ==========================================================

**AMASS is z-up.** htd-refine's world is y-up, so the motion is rotated by +90° about x
(``R_x = [[1,0,0],[0,0,−1],[0,1,0]]``, which takes +y to +z). SMPL rotates the body about
its pelvis, not about ``transl``'s origin, so rotating the world changes ``transl`` by the
pelvis offset: ``root' = R_x · root`` and ``trans' = R_x (trans + J0) − J0`` with ``J0`` the
rest pelvis of ``body`` (default ``SkeletonBody(family)``, an approximation of the real
model's shape-dependent pelvis: a few millimetres for average shapes).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...core.errors import InputError
from ...core.geometry import rigid_transform_root as rigid_params
from ..atomic import save_npz

R_YUP_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
POSE_DIMS = {"smpl": 72, "smplh": 156, "smplx": 165}


def amass_arrays(seq, *, body=None, model_type=None, z_up: bool = True) -> dict:
    """The AMASS fields of ``seq``; ``model_type`` defaults to the sequence's family."""
    model = (model_type or seq.family).lower()
    if model not in POSE_DIMS:
        raise InputError(f"unknown AMASS model type {model!r}; expected one of {tuple(POSE_DIMS)}")
    src = seq.meta.get("source", "input")
    if model == "smpl" and seq.body_pose.shape[1] != 69 and seq.family != "smpl":
        raise InputError(
            f"{src}: field 'family' is {seq.family}: cannot be written as SMPL (transl conventions differ)"
        )
    if model != "smpl" and seq.family == "smpl":
        raise InputError(
            f"{src}: field 'family' is smpl: cannot be written as SMPL-H/SMPL-X (transl conventions differ)"
        )
    T = seq.num_frames
    go, tr = np.asarray(seq.global_orient, np.float64), np.asarray(seq.transl, np.float64)
    if z_up:
        J0 = rest_pelvis(default_body(seq.family, body), seq.betas)
        go, tr = rigid_params(go, tr, np.broadcast_to(R_YUP_TO_ZUP, (T, 3, 3)), np.zeros((T, 3)), J0)
    poses = np.zeros((T, POSE_DIMS[model]), np.float64)
    poses[:, :3] = go
    n = min(seq.body_pose.shape[1], POSE_DIMS[model] - 3, 69 if model == "smpl" else 63)
    poses[:, 3 : 3 + n] = seq.body_pose[:, :n]
    from .gvhmr import model_betas

    betas = model_betas(seq).astype(np.float64)
    return dict(
        poses=poses.astype(np.float32),
        trans=tr.astype(np.float32),
        betas=betas.astype(np.float32),
        mocap_framerate=np.float64(seq.fps),
        mocap_frame_rate=np.float64(seq.fps),
        gender=np.str_("neutral"),
        surface_model_type=np.str_(model),
    )


def write_amass(path, seq, *, body=None, model_type=None, z_up: bool = True) -> Path:
    """Write ``seq`` as an AMASS-style npz (z-up unless ``z_up=False``), atomically."""
    return save_npz(path, **amass_arrays(seq, body=body, model_type=model_type, z_up=z_up))
