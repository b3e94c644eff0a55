"""Small rotation helpers shared by the mocap loaders (numpy, batched)."""

from __future__ import annotations

import numpy as np


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Right-handed rotation matrices about a principal axis.

    ``axis`` is 'x', 'y' or 'z' (any case); ``angle`` in radians, shape (...).
    Returns (..., 3, 3).
    """
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    o, i = np.zeros_like(angle), np.ones_like(angle)
    a = axis.lower()
    if a == "x":
        rows = [[i, o, o], [o, c, -s], [o, s, c]]
    elif a == "y":
        rows = [[c, o, s], [o, i, o], [-s, o, c]]
    elif a == "z":
        rows = [[c, -s, o], [s, c, o], [o, o, i]]
    else:
        raise ValueError(f"unknown rotation axis {axis!r}")
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised here, -> (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = q / np.where(n > 0, n, 1.0)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def forward_kinematics(parents: np.ndarray, local_rot: np.ndarray,
                       local_trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions from local ones.

    ``local_rot`` (T, J, 3, 3), ``local_trans`` (T, J, 3) or (J, 3): the
    joint's origin in its parent's frame (root: in the world).  Parents must
    precede children.  Returns (global_rot (T,J,3,3), global_pos (T,J,3)).
    """
    t, j = local_rot.shape[:2]
    lt = np.broadcast_to(local_trans, (t, j, 3))
    g_rot = np.empty_like(local_rot)
    g_pos = np.empty((t, j, 3))
    for k in range(j):
        p = int(parents[k])
        if p < 0:
            g_rot[:, k] = local_rot[:, k]
            g_pos[:, k] = lt[:, k]
        else:
            if p >= k:
                raise ValueError(f"joint {k} has parent {p} that does not precede it")
            g_rot[:, k] = g_rot[:, p] @ local_rot[:, k]
            g_pos[:, k] = g_pos[:, p] + np.einsum("tab,tb->ta", g_rot[:, p], lt[:, k])
    return g_rot, g_pos
