"""DeepMimic humanoid3d motion reader (``.txt`` files that are JSON).

A motion file is ``{"Loop": ..., "Frames": [[...44 numbers...], ...]}``; each
row is ``[dt, root_pos(3), root_quat(w,x,y,z), chest q, neck q, r_hip q,
r_knee angle, r_ankle q, r_shoulder q, r_elbow angle, l_hip q, l_knee angle,
l_ankle q, l_shoulder q, l_elbow angle]``.  Spherical joints carry a local
quaternion (w, x, y, z) relative to the parent; revolute joints (knees,
elbows) one angle in radians about their local Z axis; wrists are fixed.
``dt`` is the duration of that frame, so frame i starts at sum(dt[:i]);
spacing can be uneven.  Metres, world y-up.

Joint positions are joint origins: ``p_j = p_parent + R_parent @ attach_j``
with ``R_j = R_parent @ q_j``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ._rot import axis_rotation, forward_kinematics, quat_wxyz_to_matrix
from .bvh import _snap_fps
from .clip import MocapClip

__all__ = ["DEEPMIMIC_JOINTS", "DEEPMIMIC_PARENTS", "DEEPMIMIC_OFFSETS", "load_deepmimic",
           "is_deepmimic_file"]

# Skeleton of the humanoid3d character, copied from the joint attach points
# (AttachX/Y/Z, metres, in the parent frame) in DeepMimic's
# data/characters/humanoid3d.txt (xbpeng/DeepMimic commit 1f915c5).  All
# AttachTheta are zero there.  Embedded so that loading needs no data folder.
DEEPMIMIC_JOINTS = [
    "root", "chest", "neck", "right_hip", "right_knee", "right_ankle",
    "right_shoulder", "right_elbow", "right_wrist", "left_hip", "left_knee",
    "left_ankle", "left_shoulder", "left_elbow", "left_wrist",
]
DEEPMIMIC_PARENTS = np.array([-1, 0, 1, 0, 3, 4, 1, 6, 7, 0, 9, 10, 1, 12, 13])
DEEPMIMIC_OFFSETS = np.array([
    [0.0, 0.0, 0.0],            # root
    [0.0, 0.236151, 0.0],       # chest
    [0.0, 0.223894, 0.0],       # neck
    [0.0, 0.0, 0.084887],       # right_hip
    [0.0, -0.421546, 0.0],      # right_knee
    [0.0, -0.40987, 0.0],       # right_ankle
    [-0.02405, 0.2435, 0.18311],  # right_shoulder
    [0.0, -0.274788, 0.0],      # right_elbow
    [0.0, -0.258947, 0.0],      # right_wrist (fixed)
    [0.0, 0.0, -0.084887],      # left_hip
    [0.0, -0.421546, 0.0],      # left_knee
    [0.0, -0.40987, 0.0],       # left_ankle
    [-0.02405, 0.2435, -0.18311],  # left_shoulder
    [0.0, -0.274788, 0.0],      # left_elbow
    [0.0, -0.258947, 0.0],      # left_wrist (fixed)
])
# joint kinds in frame order (root handled separately); None = fixed (wrist)
_KIND = [None, "s", "s", "s", "r", "s", "s", "r", None, "s", "r", "s", "s", "r", None]
_FRAME_LEN = 1 + 3 + 4 + sum(4 if k == "s" else 1 for k in _KIND[1:] if k)


def is_deepmimic_file(path: str | os.PathLike) -> bool:
    """Cheap check: a ``.txt`` whose first KiB looks like JSON with ``"Frames"``."""
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            head = fh.read(1024)
    except OSError:
        return False
    return head.lstrip().startswith("{") and '"Frames"' in head


def load_deepmimic(path: str | os.PathLike) -> MocapClip:
    """Load a DeepMimic humanoid3d motion as a :class:`MocapClip`.

    ``times`` holds the per-frame timestamps (seconds, from the dt column);
    ``fps`` is 1 / median dt.
    """
    path = str(path)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            doc = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise ValueError(f"{path}: no 'Frames' field (not a DeepMimic motion)")
    try:
        frames = np.asarray(doc["Frames"], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: 'Frames' rows must be equal-length number lists") from None
    if frames.ndim != 2 or frames.shape[1] != _FRAME_LEN or len(frames) == 0:
        raise ValueError(f"{path}: 'Frames' must be (T, {_FRAME_LEN}), got {frames.shape}")
    dt = frames[:, 0]
    if np.any(dt[:-1] <= 0):
        raise ValueError(f"{path}: 'Frames' dt column must be positive")
    times = np.concatenate([[0.0], np.cumsum(dt[:-1])])
    local = _local_rotations(frames)
    trans = np.broadcast_to(DEEPMIMIC_OFFSETS, (len(frames), 15, 3)).copy()
    trans[:, 0] = frames[:, 1:4]
    _, pos = forward_kinematics(DEEPMIMIC_PARENTS, local, trans)
    step = dt[:-1] if len(dt) > 1 else dt
    return MocapClip(
        name=Path(path).stem, joint_names=list(DEEPMIMIC_JOINTS), parents=DEEPMIMIC_PARENTS,
        positions=pos, fps=_snap_fps(float(1.0 / np.median(step))), source=path, skeleton="deepmimic",
        local_rotations=local, offsets=DEEPMIMIC_OFFSETS.copy(), times=times,
        meta={"loop": doc.get("Loop"), "uneven_dt": bool(np.ptp(step) > 1e-6)},
    )


def _local_rotations(frames: np.ndarray) -> np.ndarray:
    t = len(frames)
    local = np.broadcast_to(np.eye(3), (t, 15, 3, 3)).copy()
    local[:, 0] = quat_wxyz_to_matrix(frames[:, 4:8])
    col = 8
    for j, kind in enumerate(_KIND):
        if kind == "s":
            local[:, j] = quat_wxyz_to_matrix(frames[:, col:col + 4])
            col += 4
        elif kind == "r":
            local[:, j] = axis_rotation("z", frames[:, col])
            col += 1
    return local
