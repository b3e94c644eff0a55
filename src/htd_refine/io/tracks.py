"""Tracks and the final sequence of a reader: which track to read, the sequence it becomes, a placeholder camera."""
from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .validate import check_fps, check_image_size, check_sequence, warn_note


def select_track(path, lengths: dict, track=None):
    """Track id to read: ``track`` if given (must exist), else the longest (ties: the first)."""
    if not lengths:
        raise InputError(f"{path}: no person tracks in the file")
    if track is None:
        return max(lengths, key=lambda k: lengths[k])
    for k in lengths:
        if k == track or str(k) == str(track):
            return k
    raise InputError(f"{path}: no track {track!r}; tracks are {list(lengths)}")


def make_sequence(path, *, go_w, body_pose, transl_w, R_w2c, t_w2c, K, fps, family, betas=None,
                  image_size=None, kp2d=None, kp2d_conf=None, incam=None, meta=None, notes=None):
    """Build a :class:`~htd_refine.sequence.MotionSequence` (float32) and collect notes.

    ``incam``: dict(global_orient, transl) of camera-frame parameters, kept in ``meta['incam']``.
    """
    from ..sequence import MotionSequence

    notes = list(notes or [])
    meta = dict(meta or {})
    f32 = lambda a: None if a is None else np.ascontiguousarray(np.asarray(a, np.float32))  # noqa: E731
    if incam is not None:
        meta["incam"] = {k: f32(v) for k, v in incam.items()}
    meta.setdefault("source", str(path))
    meta["notes"] = list(meta.get("notes", [])) + notes
    try:
        seq = MotionSequence(
            global_orient=f32(go_w), body_pose=f32(body_pose), transl=f32(transl_w), R_w2c=f32(R_w2c),
            t_w2c=f32(t_w2c), K=f32(K), fps=check_fps(fps, path), family=family,
            betas=None if betas is None else f32(np.asarray(betas).reshape(-1)),
            image_size=check_image_size(image_size, path),
            kp2d=f32(kp2d), kp2d_conf=f32(kp2d_conf), meta=meta,
        )
    except ValueError as e:
        if isinstance(e, InputError):
            raise
        raise InputError(str(e)) from None
    return check_sequence(seq, path)


def static_camera(path, T: int, notes: list, image_size=None, K=None):
    """Identity world-to-camera for all frames (with a warning): used when a file has no camera."""
    from .npz import default_camera

    warn_note(notes, f"{path}: no camera in the input; using a static identity camera (world = camera frame)")
    R, t, K0 = default_camera(T, image_size or (1920, 1080))
    return R, t, (K0 if K is None else K)
