"""ASE / AMP motion reader (poselib ``SkeletonMotion`` saved as ``.npy``).

The files are ``np.save`` of a 0-d object array holding the pickled dict
from poselib's ``SkeletonMotion.to_dict()``:

* ``rotation.arr`` (T, J, 4) local joint quaternions **x, y, z, w**
  (``is_local`` True), each relative to the parent (root: to the world);
* ``root_translation.arr`` (T, 3) metres;
* ``skeleton_tree``: ``node_names``, ``parent_indices.arr`` (J,),
  ``local_translation.arr`` (J, 3) metres in the parent frame;
* ``fps``.

We never ``np.load(allow_pickle=True)``: the payload goes through the
restricted unpickler (:func:`htd_refine.core.safe_pickle.load_npy_pickled`).

The files are **Z-up**.  We rotate the world by -90 deg about +x,
``R = [[1,0,0],[0,0,1],[0,-1,0]]``: (x, y, z) -> (x, z, -y).  It is a proper
rotation (keeps right-handedness), maps up +z to +y and keeps x.  The prop
bodies ``sword`` and ``shield`` (sword/shield clips) are dropped.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from htd_refine.core.safe_pickle import load_npy_pickled

from ._rot import forward_kinematics, quat_wxyz_to_matrix
from .bvh import _snap_fps
from .clip import MocapClip

__all__ = ["ZUP_TO_YUP", "ASE_PROPS", "load_ase", "is_ase_file"]

#: world change of basis Z-up -> Y-up (rotation -90 deg about x)
ZUP_TO_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: non-human bodies to drop
ASE_PROPS = ("sword", "shield")


def is_ase_file(path: str | os.PathLike) -> bool:
    """An ``.npy`` whose header declares an object array (pickled payload)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError:
        return False
    return head.startswith(b"\x93NUMPY") and b"'descr': '|O'" in head


def _arr(path: str, d: Any, *keys: str) -> np.ndarray:
    """``d[k1][k2]...`` unwrapping poselib's ``{'arr': ..., 'context': ...}``."""
    cur = d
    for k in keys:
        if not isinstance(cur, dict) or k not in cur:
            raise ValueError(f"{path}: missing field '{'.'.join(keys)}'")
        cur = cur[k]
    if isinstance(cur, dict) and "arr" in cur:
        cur = cur["arr"]
    return np.asarray(cur)


def load_ase(path: str | os.PathLike, *, drop: tuple[str, ...] = ASE_PROPS) -> MocapClip:
    """Load an ASE/AMP ``.npy`` motion as a y-up :class:`MocapClip` (metres)."""
    path = str(path)
    d = load_npy_pickled(path)
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected a pickled dict, got {type(d).__name__}")
    if d.get("is_local") is False:
        raise ValueError(f"{path}: global-rotation SkeletonState files are not supported")
    quat_xyzw = _arr(path, d, "rotation").astype(np.float64)
    root = _arr(path, d, "root_translation").astype(np.float64)
    names = [str(n) for n in d.get("skeleton_tree", {}).get("node_names", [])]
    parents = _arr(path, d, "skeleton_tree", "parent_indices").astype(np.int64)
    offsets = _arr(path, d, "skeleton_tree", "local_translation").astype(np.float64)
    fps = float(np.asarray(d.get("fps", 0)))
    t, j = quat_xyzw.shape[:2]
    if quat_xyzw.shape != (t, j, 4) or len(names) != j or parents.shape != (j,) \
            or offsets.shape != (j, 3) or root.shape != (t, 3):
        raise ValueError(f"{path}: inconsistent shapes rotation {quat_xyzw.shape}, "
                         f"names {len(names)}, parents {parents.shape}, "
                         f"local_translation {offsets.shape}, root_translation {root.shape}")
    if fps <= 0:
        raise ValueError(f"{path}: field 'fps' missing or not positive")

    local = quat_wxyz_to_matrix(quat_xyzw[..., [3, 0, 1, 2]])
    local[:, 0] = ZUP_TO_YUP @ local[:, 0]  # root orientation in the y-up world
    trans = np.broadcast_to(offsets, (t, j, 3)).copy()
    trans[:, 0] = root @ ZUP_TO_YUP.T
    _, pos = forward_kinematics(parents, local, trans)

    keep = _keep_without(names, parents, drop)
    remap = {old: new for new, old in enumerate(keep)}
    return MocapClip(
        name=Path(path).stem, joint_names=[names[k] for k in keep],
        parents=np.array([remap.get(int(parents[k]), -1) for k in keep]),
        positions=pos[:, keep], fps=_snap_fps(fps), source=path, skeleton="ase",
        local_rotations=local[:, keep], offsets=offsets[keep],
        meta={"up_axis_in_file": "z", "dropped": [n for n in names if n in drop]},
    )


def _keep_without(names: list[str], parents: np.ndarray, drop: tuple[str, ...]) -> list[int]:
    """Indices of joints that are neither in ``drop`` nor below one."""
    gone: set[int] = set()
    for k, n in enumerate(names):
        p = int(parents[k])
        if n in drop or (p >= 0 and p in gone):
            gone.add(k)
    return [k for k in range(len(names)) if k not in gone]
