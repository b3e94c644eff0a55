"""Array checks shared by the readers, the cue loader, ``export`` and ``eval``, and the plausible ranges.

Every failure raises :class:`~htd_refine.core.errors.InputError` with the file and the field in
the message. Repairs that change the data (gap filling in :mod:`~htd_refine.io.gaps`, unit
rescaling in :mod:`~htd_refine.io.units`, a missing camera) emit a :class:`UserWarning` and
append a line to the notes list the caller keeps for ``meta['notes']`` (:func:`warn_note`).
:func:`check_sequence` is the one validation every reader's result goes through.
"""
from __future__ import annotations

import warnings
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError

# ---------------------------------------------------------------------------------------
# Plausible ranges (one place; docs/io.md lists them)
# ---------------------------------------------------------------------------------------
#: fewest frames a track may have (velocities and accelerations need 3, the optimizer 4)
MIN_FRAMES = 4
#: translations (world and camera) beyond this many metres are garbage, not a person in a video
MAX_TRANSL_M = 1e4
#: frame rates must lie in (0, MAX_FPS]
MAX_FPS = 1000.0
#: axis-angle magnitudes beyond this (rad) are garbage (HMR methods write < 2π)
MAX_AXIS_ANGLE = 100.0
#: |betas| beyond this are garbage (SMPL-family shapes lie within about ±5)
MAX_BETA = 100.0
#: pixel coordinates (keypoints, principal points, focal lengths) beyond this are garbage
MAX_PIXELS = 1e6
#: rotation matrices: max |RᵀR − I| and |det R − 1| accepted (float32 networks and SLAM give < 1e-5);
#: a matrix within it is used as is (scipy projects it onto the nearest rotation), one beyond it is an error
ROTATION_TOL = 1e-3


def _ints(idx) -> str:
    """Indices as plain ints (no NumPy reprs in messages), at most 10."""
    idx = [int(i) for i in np.asarray(idx).reshape(-1)[:11]]
    return str(idx[:10])[:-1] + (", ...]" if len(idx) > 10 else "]")


def _rows_bad(mask: np.ndarray) -> np.ndarray:
    """Frame indices (first axis) where any entry of ``mask`` is set."""
    if mask.ndim == 0:
        return np.flatnonzero([bool(mask)])
    return np.flatnonzero(mask.reshape(mask.shape[0], -1).any(-1))


def as_array(value, path, name: str, shape: Sequence[Optional[int]] = None, dtype=np.float64) -> np.ndarray:
    """``value`` as an array of ``shape`` (``None`` = any size), numeric and finite; else :class:`InputError`.

    Accepts NumPy arrays, torch tensors and nested lists of numbers; strings, bytes, objects
    and complex numbers are refused (naming the field), never converted.
    """
    if value is None:
        raise InputError(f"{path}: missing field {name!r}")
    if hasattr(value, "detach"):  # torch tensor, without importing torch here
        value = value.detach().cpu().numpy()
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}: field {name!r} is not a numeric array ({str(e).splitlines()[0][:80]})") from None
    if raw.dtype.kind not in "biuf":
        what = {"U": "text", "S": "bytes", "O": "Python objects", "c": "complex numbers", "V": "raw records",
                "M": "dates", "m": "time deltas"}.get(raw.dtype.kind, f"dtype {raw.dtype}")
        raise InputError(f"{path}: field {name!r} holds {what}, expected numbers")
    with np.errstate(over="ignore", invalid="ignore"):
        arr = raw.astype(dtype, copy=False)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ",".join("N" if s is None else str(s) for s in shape) + ")"
            raise InputError(f"{path}: field {name!r} has shape {tuple(arr.shape)}, expected {want}")
    check_finite(arr, path, name)
    return arr


def as_scalar(value, path, name: str) -> float:
    """One finite number (a 0-d or one-element array); else :class:`InputError` naming the field."""
    arr = as_array(value, path, name)
    if arr.size != 1:
        raise InputError(f"{path}: field {name!r} must be one number, got shape {tuple(arr.shape)}")
    return float(arr.reshape(-1)[0])


def as_vectors(value, path, name: str, n: int = 3) -> np.ndarray:
    """:func:`as_array` reshaped to ``(N, n)`` (e.g. TRAM's ``(N,1,3)`` translations); a size not divisible by n is
    an error."""
    arr = as_array(value, path, name)
    if arr.size % n or (arr.ndim and arr.shape[-1] != n):
        raise InputError(f"{path}: field {name!r} has shape {tuple(arr.shape)}, expected (N,{n})")
    return arr.reshape(-1, n)


def frame_ids_or_none(value) -> Optional[np.ndarray]:
    """``value`` as (N,) int64 frame indices if it is a finite numeric array, else None (for track summaries:
    a garbled track that is not read must not stop the one that is; reading it names the field)."""
    if value is None or isinstance(value, (dict, str, bytes)):
        return None
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "biuf" or (a.dtype.kind == "f" and not np.isfinite(a).all()):
            return None
        return a.reshape(-1).astype(np.int64)
    except (TypeError, ValueError, OverflowError):
        return None


def check_finite(arr: np.ndarray, path, name: str) -> None:
    if arr.dtype.kind in "fc" and not np.isfinite(arr).all():
        bad = _rows_bad(~np.isfinite(arr))
        raise InputError(f"{path}: field {name!r} has NaN/Inf at indices {_ints(bad)}")


def check_max_abs(arr, path, name: str, limit: float, unit: str, per_row: bool = False) -> None:
    """|values| (or the norm of each last-axis vector, ``per_row``) below ``limit``; else an error naming the frames."""
    a = np.asarray(arr, np.float64)
    if a.size == 0:
        return
    with np.errstate(over="ignore", invalid="ignore"):  # 1e300² overflows to inf: still refused below
        mag = np.linalg.norm(a, axis=-1) if per_row else np.abs(a)
    bad = mag >= limit
    if bad.any():
        frames = _rows_bad(bad)
        raise InputError(
            f"{path}: field {name!r} has implausible values (up to {float(mag.max()):.3g} {unit}; "
            f"limit {limit:g} {unit}) at indices {_ints(frames)}"
        )


def check_min_frames(n: int, path, name: str) -> None:
    if int(n) < MIN_FRAMES:
        raise InputError(f"{path}: field {name!r} has {int(n)} frame(s); at least {MIN_FRAMES} are needed")


def check_fps(fps, path, name: str = "fps") -> float:
    """A frame rate in (0, :data:`MAX_FPS`]; returns it as float."""
    if np.size(fps) != 1:
        raise InputError(f"{path}: field {name!r} must be a scalar, got shape {tuple(np.shape(fps))}")
    try:
        f = float(np.asarray(fps, np.float64).reshape(-1)[0])
    except (TypeError, ValueError):
        raise InputError(f"{path}: field {name!r} must be a number (frames per second)") from None
    if not (np.isfinite(f) and 0.0 < f <= MAX_FPS):
        raise InputError(f"{path}: field {name!r} must be positive and at most {MAX_FPS:g} fps, got {f:g}")
    return f


def check_image_size(size, path, name: str = "image_size") -> Optional[tuple[int, int]]:
    """(width, height) of positive whole pixels below :data:`MAX_PIXELS`, or None."""
    if size is None:
        return None
    try:
        a = np.asarray(size)
        ok = a.dtype.kind in "biuf" and a.size == 2 and np.isfinite(a.astype(np.float64)).all()
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"{path}: field {name!r} must be two numbers (width, height in pixels)")
    w, h = (float(v) for v in a.reshape(-1))
    if not (0 < w < MAX_PIXELS and 0 < h < MAX_PIXELS) or w != int(w) or h != int(h):
        raise InputError(f"{path}: field {name!r} is {w:g}x{h:g}; width and height must be positive whole pixels")
    return int(w), int(h)


def check_intrinsics(K, path, name: str = "K") -> np.ndarray:
    """(…,3,3) intrinsics: finite, focal lengths > 0, |entries| < :data:`MAX_PIXELS`."""
    K = np.asarray(K, np.float64)
    check_finite(K, path, name)
    if K.shape[-2:] != (3, 3):
        raise InputError(f"{path}: field {name!r} has shape {tuple(K.shape)}, expected (3,3) or (T,3,3)")
    Kf = K.reshape(-1, 3, 3)
    bad = np.flatnonzero((Kf[:, 0, 0] <= 0) | (Kf[:, 1, 1] <= 0))
    if bad.size:
        raise InputError(
            f"{path}: field {name!r} has a focal length <= 0 (fx {float(Kf[bad[0], 0, 0]):g}, "
            f"fy {float(Kf[bad[0], 1, 1]):g}) at indices {_ints(bad)}"
        )
    check_max_abs(Kf, path, name, MAX_PIXELS, "px")
    return K


def check_rotations(R, path, name: str, tol: float = ROTATION_TOL) -> np.ndarray:
    """(…,3,3) rotation matrices: finite, orthonormal and det +1 within ``tol``; else an error naming the field."""
    R = np.asarray(R, np.float64)
    if R.shape[-2:] != (3, 3):
        raise InputError(f"{path}: field {name!r} has shape {tuple(R.shape)}, expected (...,3,3) rotation matrices")
    check_finite(R, path, name)
    Rf = R.reshape(-1, 3, 3)
    if Rf.shape[0] == 0:
        return R
    with np.errstate(over="ignore", invalid="ignore"):
        orth = np.abs(np.einsum("nji,njk->nik", Rf, Rf) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(Rf)
    orth, det = np.nan_to_num(orth, nan=np.inf), np.nan_to_num(det, nan=np.inf)
    bad = (orth > tol) | (np.abs(det - 1.0) > tol)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        lead = R.shape[:-2]
        where = np.unravel_index(np.flatnonzero(bad), lead) if lead else ()
        frames = np.unique(where[0]) if lead else np.array([0])
        raise InputError(
            f"{path}: field {name!r} is not a rotation (max |RᵀR − I| = {float(orth[i]):.3g}, "
            f"det = {float(det[i]):.3g}; tolerance {tol:g}) at indices {_ints(frames)}"
        )
    return R


def check_lengths(path, **arrays) -> int:
    """All arrays share their first dimension; returns it. Names the mismatching fields."""
    lengths = {k: int(np.shape(v)[0]) for k, v in arrays.items() if v is not None}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k!r}: {n}" for k, n in lengths.items())
        raise InputError(f"{path}: fields have different numbers of frames ({desc})")
    n = next(iter(lengths.values()), 0)
    if n == 0:
        raise InputError(f"{path}: empty track (fields {sorted(lengths)} have 0 frames)")
    return n


def warn_note(notes: list, message: str) -> None:
    warnings.warn(message, stacklevel=3)
    notes.append(message)


def check_sequence(seq, path=None):
    """The one validation every reader's result goes through (and ``export``/``refine`` inputs with it).

    Refuses (an :class:`InputError` naming ``path`` and the field): fewer than
    :data:`MIN_FRAMES` frames; NaN/Inf anywhere (also after the float32 cast: a float64
    1e300 overflows); |axis-angle| ≥ :data:`MAX_AXIS_ANGLE` rad; |transl|, |t_w2c| ≥
    :data:`MAX_TRANSL_M` m; R_w2c that is not a rotation (:data:`ROTATION_TOL`); focal
    lengths ≤ 0; fps outside (0, :data:`MAX_FPS`]; non-positive image sizes; |betas| ≥
    :data:`MAX_BETA`; keypoints beyond :data:`MAX_PIXELS` px. Returns ``seq`` (confidences
    clipped to [0, 1]).
    """
    path = path if path is not None else seq.meta.get("source", "input")
    check_min_frames(seq.num_frames, path, "global_orient")
    for name in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "betas", "kp2d", "kp2d_conf"):
        v = getattr(seq, name)
        if v is not None:
            v = np.asarray(v)
            if v.dtype.kind not in "biuf":
                raise InputError(f"{path}: field {name!r} holds {v.dtype}, expected numbers")
            check_finite(v, path, name)
    T = seq.num_frames
    check_max_abs(seq.global_orient, path, "global_orient", MAX_AXIS_ANGLE, "rad", per_row=True)
    check_max_abs(np.asarray(seq.body_pose).reshape(T, -1, 3), path, "body_pose", MAX_AXIS_ANGLE, "rad", per_row=True)
    check_max_abs(seq.transl, path, "transl", MAX_TRANSL_M, "m", per_row=True)
    check_max_abs(seq.t_w2c, path, "t_w2c", MAX_TRANSL_M, "m", per_row=True)
    check_rotations(seq.R_w2c, path, "R_w2c")
    check_intrinsics(seq.K, path, "K")
    check_fps(seq.fps, path, "fps")
    check_image_size(seq.image_size, path, "image_size")
    if seq.betas is not None:
        check_max_abs(seq.betas, path, "betas", MAX_BETA, "")
    if seq.kp2d is not None:
        check_max_abs(seq.kp2d, path, "kp2d", MAX_PIXELS, "px")
    if seq.kp2d_conf is not None:
        if np.shape(seq.kp2d_conf) != (T, 17):
            raise InputError(f"{path}: field 'kp2d_conf' has shape {tuple(np.shape(seq.kp2d_conf))}, expected ({T},17)")
        seq.kp2d_conf = np.clip(np.asarray(seq.kp2d_conf, np.float32), 0.0, 1.0)
    return seq


def check_finite_output(out_path, what: str = "result", **arrays) -> None:
    """Every array finite, else :class:`~htd_refine.core.errors.OutputError` naming the output and the field.

    Called just before an output is written: nothing non-finite ever reaches a file.
    """
    from ..core.errors import OutputError

    for name, v in arrays.items():
        if v is None:
            continue
        if hasattr(v, "detach"):
            v = v.detach().cpu().numpy()
        a = np.asarray(v)
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            bad = _rows_bad(~np.isfinite(a))
            raise OutputError(
                f"{out_path}: not written: the {what} has NaN/Inf in field {name!r} at indices {_ints(bad)}"
            )
