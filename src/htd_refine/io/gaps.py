"""Gap filling of a track's frame indices (slerp for rotations, linear for translations).

A repair that changes the data: it warns and appends a line to the caller's notes
(:func:`~htd_refine.io.validate.warn_note`); a refused gap is an
:class:`~htd_refine.core.errors.InputError` naming the file and the missing frames.
"""
from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .validate import check_min_frames, warn_note

#: gaps of at most this many missing frames are filled by interpolation
MAX_FILL_GAP = 5


def fill_gaps(path, frames, rot: dict, lin: dict, notes: list, *, max_gap: int = MAX_FILL_GAP,
              long_gaps: str = "longest") -> tuple[np.ndarray, dict, dict]:
    """Make a track's frame indices contiguous.

    frames: (N,) integer frame indices of the samples, strictly increasing after sorting.
    rot: name → (N, K, 3) or (N, 3) axis-angle fields (interpolated with slerp per joint).
    lin: name → (N, ...) fields interpolated linearly (translations, keypoints).
    Gaps of ≤ ``max_gap`` missing frames are filled. A longer gap is refused
    (``long_gaps="refuse"``: :class:`InputError` naming the gap) or the longest gap-free
    segment is kept (``"longest"``, the default) with a note.
    Returns dense frames (M,), rot and lin dicts of M samples.
    """
    frames = np.asarray(frames).astype(np.int64).reshape(-1)
    if frames.size == 0:
        raise InputError(f"{path}: empty track (no frames)")
    order = np.argsort(frames, kind="stable")
    frames = frames[order]
    rot = {k: np.asarray(v)[order] for k, v in rot.items()}
    lin = {k: np.asarray(v)[order] for k, v in lin.items()}
    if np.any(np.diff(frames) == 0):
        dup = frames[1:][np.diff(frames) == 0]
        raise InputError(f"{path}: duplicate frame indices {dup[:10].tolist()}")
    missing = np.diff(frames) - 1
    long_ = np.flatnonzero(missing > max_gap)
    if long_.size:
        gaps = ", ".join(f"{frames[i] + 1}..{frames[i + 1] - 1}" for i in long_[:5])
        if long_gaps == "refuse":
            raise InputError(f"{path}: frame indices have gaps longer than {max_gap} frames "
                             f"(missing frames {gaps}); split the track or pass long_gaps='longest'")
        bounds = np.concatenate(([0], long_ + 1, [frames.size]))
        seg = int(np.argmax(np.diff(bounds)))
        a, b = int(bounds[seg]), int(bounds[seg + 1])
        warn_note(notes, f"{path}: frame gaps longer than {max_gap} frames (missing {gaps}); "
                         f"kept the longest gap-free segment, frames {frames[a]}..{frames[b - 1]}")
        frames = frames[a:b]
        check_min_frames(frames.size, path, "frames (longest gap-free segment)")
        rot = {k: v[a:b] for k, v in rot.items()}
        lin = {k: v[a:b] for k, v in lin.items()}
        missing = np.diff(frames) - 1
    if not np.any(missing > 0):
        return frames, rot, lin
    dense = np.arange(frames[0], frames[-1] + 1)
    n_filled = int(missing.sum())
    warn_note(notes, f"{path}: filled {n_filled} missing frame(s) in {int((missing > 0).sum())} short gap(s) "
                     f"by interpolation (slerp for rotations, linear for translations)")
    from scipy.spatial.transform import Rotation, Slerp  # lazy: scipy.spatial costs start-up time

    out_rot = {}
    for k, v in rot.items():
        shp = v.shape
        flat = v.reshape(shp[0], -1, 3)
        res = np.empty((dense.size, flat.shape[1], 3))
        for j in range(flat.shape[1]):
            res[:, j] = Slerp(frames, Rotation.from_rotvec(flat[:, j]))(dense).as_rotvec()
        out_rot[k] = res.reshape((dense.size,) + shp[1:]).astype(v.dtype)
    out_lin = {}
    for k, v in lin.items():
        flat = v.reshape(v.shape[0], -1).astype(np.float64)
        res = np.stack([np.interp(dense, frames, flat[:, c]) for c in range(flat.shape[1])], -1)
        out_lin[k] = res.reshape((dense.size,) + v.shape[1:]).astype(v.dtype)
    return dense, out_rot, out_lin
