"""BVH export of the SMPL skeleton (Blender, Maya, Unity, MotionBuilder import it), and re-import.

The skeleton is SMPL's kinematic tree with SMPL's joint names (``pelvis``, ``left_hip``, ...):
24 joints for SMPL sequences (``body_pose (T,69)``), the 22 body joints for SMPL-H/SMPL-X
(``(T,63)``). Bone ``OFFSET``\\ s are the rest joints of ``body`` (default
``SkeletonBody(family)``), ``J_j − J_parent(j)``, in the rest pose of SMPL (T-pose facing +z,
y up). The file is **y-up** like the world of htd-refine (Blender's importer turns y-up into
its z-up by default).

Channels: the root has ``Xposition Yposition Zposition`` + 3 rotations, every other joint
3 rotations, intrinsic Euler angles in ``order`` (default ``ZXY``: ``R = Rz Rx Ry``) in degrees.
The root's ``OFFSET`` is zero and its position channels hold the world **pelvis**
position ``transl + J0`` (importers differ on whether root position channels add to the
offset or replace it; with a zero offset both read the same). Local joint rotations are the
SMPL ones unchanged (the BVH rest pose is SMPL's rest pose).

Units: ``units="cm"`` (default; what Blender's, Maya's and MotionBuilder's importers expect at
scale 1 for human-sized rigs, and what Unity's humanoid import assumes) or ``"m"``. The frame
time is ``1/fps``. :func:`read_smpl_bvh` reads such a file back into SMPL parameters.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import betas_apply
from ...conventions import SMPL_JOINT_NAMES, SMPL_PARENTS
from ...core.errors import InputError
from ...core.geometry import rotmat, rotvec

UNITS = {"cm": 100.0, "m": 1.0}


def _rest_joints(body, betas) -> np.ndarray:
    b = None
    if betas_apply(body, betas, open_shape_space=False):
        import torch

        b = torch.as_tensor(np.asarray(betas, np.float32).reshape(-1), dtype=body.dtype)
    return body.rest_joints(b).detach().cpu().double().numpy()


def bvh_skeleton(seq, body=None):
    """(names, parents, offsets (J,3) metres, J0 (3,)) of the exported skeleton."""
    J = 24 if seq.body_pose.shape[1] == 69 else 22
    if body is None:  # the open skeleton, mean shape (an HMR file's betas are not its coefficients); no torch
        from ...body.mesh import open_rest_joints

        rest = open_rest_joints(seq.family)[:J]
    else:
        rest = _rest_joints(body, seq.betas)[:J]
    parents = np.array(SMPL_PARENTS[:J])
    offsets = rest - rest[np.maximum(parents, 0)]
    offsets[0] = 0.0
    return list(SMPL_JOINT_NAMES[:J]), parents, offsets, rest[0]


def export_bvh(path, seq, *, body=None, units: str = "cm", order: str = "ZXY") -> Path:
    """Write ``seq``'s world motion as a BVH file (atomically)."""
    from ...mocap.bvh import write_bvh
    from ..validate import check_fps

    if units not in UNITS:
        raise InputError(f"units must be one of {tuple(UNITS)}, got {units!r}")
    check_fps(seq.fps, seq.meta.get("source", "input"), "fps")  # Frame Time 1/fps must be a positive number
    names, parents, offsets, J0 = bvh_skeleton(seq, body)
    J, T = len(names), seq.num_frames
    pose = np.concatenate([seq.global_orient[:, None], seq.body_pose.reshape(T, -1, 3)[:, :J - 1]], 1)
    local = rotmat(pose)  # (T,J,3,3)
    s = UNITS[units]
    root = (np.asarray(seq.transl, np.float64) + J0) * s
    path = Path(path)
    from ..atomic import atomic_path

    with atomic_path(path, suffix=".bvh") as tmp:  # our temp naming, the replaced file's mode, errors name path
        write_bvh(tmp, names, parents, offsets * s, root, local, seq.fps, order=order)
    return path


def read_smpl_bvh(path, *, body=None, family: str = "smpl", betas=None):
    """Read a BVH written by :func:`export_bvh` → ``(global_orient (T,3), body_pose (T,63|69), transl (T,3), fps)``.

    Units (cm or m) are told from the skeleton's size; ``transl = pelvis − J0`` with ``J0`` the
    rest pelvis of ``body`` (default ``SkeletonBody(family)``: pass the family the file was
    exported from, and ``betas`` for a body with SMPL's shape space).
    """
    from ...mocap.bvh import euler_channels_to_matrix, parse_bvh

    try:
        skel, values, frame_time = parse_bvh(path)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable BVH file ({e})") from None
    names = [n for n, end in zip(skel.names, skel.is_end_site) if not end]
    J = 24 if "left_hand" in names else 22
    want = list(SMPL_JOINT_NAMES[:J])
    missing = [n for n in want if n not in skel.names]
    if missing:
        raise InputError(f"{path}: not an SMPL-skeleton BVH (missing joints {missing[:5]})")
    # rest skeleton extent → units (a human in metres spans < 3, in centimetres > 30)
    off = np.asarray(skel.offsets, np.float64)
    scale = 0.01 if np.abs(off).sum(0).max() > 30 else 1.0
    col, rot, pos = 0, {}, None
    for name, chans in zip(skel.names, skel.channels):
        rnames = [c for c in chans if c.endswith("rotation")]
        idx = [col + i for i, c in enumerate(chans) if c.endswith("rotation")]
        if any(c.endswith("position") for c in chans):
            p_idx = [col + i for i, c in enumerate(chans) if c.endswith("position")]
            if name == want[0]:
                pos = values[:, p_idx] * scale
        if rnames:
            rot[name] = euler_channels_to_matrix(rnames, values[:, idx])
        col += len(chans)
    if pos is None:
        raise InputError(f"{path}: root joint {want[0]!r} has no position channels")
    T = values.shape[0]
    eye = np.broadcast_to(np.eye(3), (T, 3, 3))
    local = np.stack([rot.get(n, eye) for n in want], 1)
    rv = rotvec(local)
    J0 = _rest_joints(default_body(family, body), betas)[0]
    fps = 1.0 / frame_time
    fps = float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps
    return rv[:, 0], rv[:, 1:].reshape(T, -1), pos - J0, fps
