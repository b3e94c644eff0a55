"""Checks and repairs shared by the HMR readers (``htd_refine.io.readers``).

Every failure raises :class:`~htd_refine.io.npz.InputError` with the file and the field in
the message. Repairs that change the data (gap filling, unit rescaling, a missing camera)
emit a :class:`UserWarning` and append a line to the notes list the caller keeps for
``meta['notes']``.

Also here, as small NumPy functions: the closed-form camera/root algebra that readers need
(:func:`extrinsics_from_roots`, :func:`incam_to_world`, :func:`world_to_incam`), a safe
``torch.load`` wrapper and an MP4 header reader for the image size. Rotations are
axis-angle (rad) in parameters; all maths in float64.
"""
from __future__ import annotations

import struct
import warnings
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

# One implementation of the root transforms serves readers, writers, simulators and the optimizer.
from ..core.geometry import extrinsics_from_roots, incam_to_world, invert_rigid, world_to_incam  # noqa: F401
from ..core.geometry import rigid_transform_root as rigid_params  # noqa: F401
from .npz import InputError

#: gaps of at most this many missing frames are filled by interpolation
MAX_FILL_GAP = 5


# ---------------------------------------------------------------------------------------
# Array checks
# ---------------------------------------------------------------------------------------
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
    """:func:`as_array` reshaped to ``(N, n)`` (e.g. TRAM's ``(N,1,3)`` translations); a size not divisible by n is an error."""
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
        raise InputError(f"{path}: field {name!r} has implausible values (up to {float(mag.max()):.3g} {unit}; "
                         f"limit {limit:g} {unit}) at indices {_ints(frames)}")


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
        raise InputError(f"{path}: field {name!r} has a focal length <= 0 (fx {float(Kf[bad[0], 0, 0]):g}, "
                         f"fy {float(Kf[bad[0], 1, 1]):g}) at indices {_ints(bad)}")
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
        raise InputError(f"{path}: field {name!r} is not a rotation (max |RᵀR − I| = {float(orth[i]):.3g}, "
                         f"det = {float(det[i]):.3g}; tolerance {tol:g}) at indices {_ints(frames)}")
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


# ---------------------------------------------------------------------------------------
# Frame indices: gaps
# ---------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------
# Units
# ---------------------------------------------------------------------------------------
def looks_like_centimetres(transl_world=None, transl_cam=None, fps: float = 30.0) -> bool:
    """Whether translations are in centimetres rather than metres.

    SMPL-family parameters carry length only in ``transl`` (rotations are unitless and the
    rest skeleton is the body model's, in metres), so the evidence is there:

    * camera-frame depth: a visible person stands 0.3–30 m from the camera; a median
      ``|z|`` above 30 is centimetres (a body in metres that far would be a few pixels);
    * world trajectory: a median distance from the world origin above 50 together with a
      median root speed above 15 "m/s", or a median distance above 300 (a body 300 m from
      the first camera or the first frame is not in the video).

    Values that would still be implausible in centimetres (any ``|τ| ≥ 100 · MAX_TRANSL_M``,
    e.g. 1e30) are garbage, not centimetres: False, and the range check then refuses them.
    This is the one rule every reader (and ``eval``) uses.
    """
    for t in (transl_cam, transl_world):
        if t is not None and np.size(t) and float(np.max(np.abs(np.asarray(t, np.float64)))) >= 100.0 * MAX_TRANSL_M:
            return False
    if transl_cam is not None and len(transl_cam):
        if float(np.median(np.abs(np.asarray(transl_cam)[:, 2]))) > 30.0:
            return True
    if transl_world is not None and len(transl_world):
        tw = np.asarray(transl_world, np.float64)
        dist = float(np.median(np.linalg.norm(tw, axis=-1)))
        speed = float(np.median(np.linalg.norm(np.diff(tw, axis=0), axis=-1))) * fps if len(tw) > 1 else 0.0
        if dist > 300.0 or (dist > 50.0 and speed > 15.0):
            return True
    return False


def centimetre_scale(path, notes: list, transl_world=None, transl_cam=None, fps: float = 30.0) -> float:
    """0.01 (with a warning and a note) when :func:`looks_like_centimetres`, else 1.0.

    Readers multiply every translation by it *before* mixing translations with the body's
    rest pelvis (metres), so that the conversions stay exact.
    """
    if looks_like_centimetres(transl_world, transl_cam, fps):
        warn_note(notes, f"{path}: translations look like centimetres (body far beyond any plausible distance "
                         f"in metres); divided all translations by 100")
        return 0.01
    return 1.0


# ---------------------------------------------------------------------------------------
# Root / camera algebra (float64). J0 = rest pelvis relative to the model origin.
# SMPL-family FK puts the pelvis at R(go)·0 + J0 + transl = J0 + transl, and every other
# joint rotates about it, so a rigid map X ↦ R X + t of the posed body is
# go' = R·go and transl' = R (transl + J0) + t − J0.
# ---------------------------------------------------------------------------------------
def rotmat(rotvec) -> np.ndarray:
    rv = np.asarray(rotvec, np.float64)
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(rv.shape[:-1] + (3, 3))


def rotvec(matrix) -> np.ndarray:
    m = np.asarray(matrix, np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec().reshape(m.shape[:-2] + (3,))


def rest_pelvis(body, betas=None) -> np.ndarray:
    """J0 (3,) metres of ``body``; betas are used only when the body has that shape space.

    The open :class:`~htd_refine.body.skeleton.SkeletonBody` has its own shape space (not
    SMPL's betas), so HMR betas are ignored for it and its family's mean pelvis is used.
    """
    from ..body.skeleton import SkeletonBody

    b = None
    if betas is not None and not isinstance(body, SkeletonBody) and getattr(body, "num_betas", 0) >= np.size(betas):
        import torch

        b = torch.as_tensor(np.asarray(betas, np.float32).reshape(-1), dtype=body.dtype, device=body.device)
    return body.rest_pelvis(b).detach().cpu().double().numpy().reshape(3)


# ---------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------
def load_torch(path, what: str = "torch file"):
    """``torch.load(weights_only=True)`` that also admits NumPy arrays (WHAM saves them); errors name the file."""
    import pickle

    import torch

    from ..core.safe_pickle import SAFE_GLOBALS

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what}")
    allowed = [v for (mod, _), v in SAFE_GLOBALS.items() if mod.startswith("numpy")]
    try:
        with torch.serialization.safe_globals(allowed):
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        msg = str(e).split("WeightsUnpickler error:")[-1].strip().splitlines()[0]
        raise InputError(f"{path}: refusing to load {what}: it needs objects beyond tensors and arrays ({msg})") from None
    except Exception as e:  # truncated zip, not a torch file, empty file
        from ..core.errors import short_reason

        msg = short_reason(str(e).splitlines()[0], 160) if str(e) else ""
        raise InputError(f"{path}: not a readable {what} ({e.__class__.__name__}: {msg})") from None


#: boxes an MP4 header walk visits at most (real files have tens; a file of tiny boxes stops here)
MP4_MAX_BOXES = 4096


def mp4_size(path) -> Optional[tuple[int, int]]:
    """Display (width, height) of an MP4/MOV from its first video ``tkhd`` box, no decoding; None if unreadable.

    The boxes ``moov`` > ``trak`` > ``tkhd`` are found by seeking from box header to box header (a few
    hundred bytes read whatever the file's size, at most :data:`MP4_MAX_BOXES` boxes); anything but a regular
    file (a FIFO, a device) is not opened. A 90°/270° rotation matrix (phone portrait videos) swaps the two.
    """
    import os
    import stat

    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            return None
        with open(path, "rb") as f:
            return _tkhd_size(f, st.st_size)
    except (OSError, struct.error):
        return None


def _mp4_boxes(f, start: int, end: int, budget: list):
    """(type, content start, end) of the boxes in ``[start, end)``, read by seeking."""
    pos = start
    while pos + 8 <= end and budget[0] > 0:
        budget[0] -= 1
        f.seek(pos)
        hdr = f.read(8)
        if len(hdr) < 8:
            return
        size, typ = struct.unpack(">I4s", hdr)
        head = 8
        if size == 1:  # 64-bit size
            ext = f.read(8)
            if len(ext) < 8:
                return
            size, head = struct.unpack(">Q", ext)[0], 16
        elif size == 0:  # to the end of the file (or the parent)
            size = end - pos
        if size < head or pos + size > end:
            return
        yield typ, pos + head, pos + size
        pos += size


def _tkhd_size(f, file_size: int) -> Optional[tuple[int, int]]:
    budget = [MP4_MAX_BOXES]
    for typ, a, b in _mp4_boxes(f, 0, file_size, budget):
        if typ != b"moov":
            continue
        for t2, a2, b2 in _mp4_boxes(f, a, b, budget):
            if t2 != b"trak":
                continue
            for t3, a3, b3 in _mp4_boxes(f, a2, b2, budget):
                if t3 != b"tkhd":
                    continue
                f.seek(a3)
                box = f.read(min(b3 - a3, 104))
                if not box:
                    continue
                o = 4 + (32 if box[0] == 1 else 20) + 16  # version/flags, times and ids, reserved/layer/volume
                if len(box) < o + 44:
                    continue
                m = struct.unpack(">9i", box[o:o + 36])
                w, h = (v / 65536.0 for v in struct.unpack(">II", box[o + 36:o + 44]))
                if w >= 1 and h >= 1:  # the first video track (audio tracks have no size)
                    if m[0] == 0 and abs(m[1]) == 65536:
                        w, h = h, w
                    return int(round(w)), int(round(h))
    return None


def image_size_near(folder: Union[str, Path]) -> Optional[tuple[tuple[int, int], str]]:
    """(width, height) and the file it came from: an MP4/MOV in ``folder``; else None."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for pat in ("*.mp4", "*.MP4", "*.mov", "*.MOV"):
        for f in sorted(folder.glob(pat)):
            size = mp4_size(f)
            if size:
                return size, str(f)
    return None


# ---------------------------------------------------------------------------------------
# Tracks and the final sequence
# ---------------------------------------------------------------------------------------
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
            raise OutputError(f"{out_path}: not written: the {what} has NaN/Inf in field {name!r} "
                              f"at indices {_ints(bad)}")


def static_camera(path, T: int, notes: list, image_size=None, K=None):
    """Identity world-to-camera for all frames (with a warning): used when a file has no camera."""
    from .npz import default_camera

    warn_note(notes, f"{path}: no camera in the input; using a static identity camera (world = camera frame)")
    R, t, K0 = default_camera(T, image_size or (1920, 1080))
    return R, t, (K0 if K is None else K)


def default_body(family: str, body=None):
    from ..body.skeleton import SkeletonBody

    return body if body is not None else SkeletonBody(family)


# ---------------------------------------------------------------------------------------
# Options checked before the work starts
# ---------------------------------------------------------------------------------------
def check_device(spec: str, flag: str = "--device") -> str:
    """A torch device string that parses and exists here (cpu, cuda, cuda:N, mps); else :class:`InputError`."""
    import torch

    try:
        dev = torch.device(str(spec))
    except (RuntimeError, TypeError, ValueError):
        raise InputError(f"{flag} {spec!r}: not a torch device (use cpu, cuda, cuda:N or mps)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            if torch.version.cuda is None:  # a CPU-only build: say what to do, not only why
                raise InputError(f"{flag} {spec!r}: this torch ({torch.__version__}) is a CPU-only build; run with "
                                 f"--device cpu, or install a CUDA build of torch {torch.__version__.split('+')[0]} "
                                 "(the pip command for your CUDA version: https://pytorch.org/get-started/locally/)")
            raise InputError(f"{flag} {spec!r}: torch {torch.__version__} was built with CUDA {torch.version.cuda} but "
                             "finds no usable GPU (driver missing or too old, or CUDA_VISIBLE_DEVICES hides it); "
                             "check nvidia-smi, or run with --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"{flag} {spec!r}: there are only {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise InputError(f"{flag} {spec!r}: no MPS device is available here")
    elif dev.type != "cpu":
        raise InputError(f"{flag} {spec!r}: device type {dev.type!r} is not supported (use cpu, cuda, cuda:N or mps)")
    return str(dev)


def check_pva_model(path, flag: str = "--pva-model") -> None:
    """A PVA-Net checkpoint that loads with ``weights_only=True`` and has its format tag; else :class:`InputError` naming it."""
    from ..cues.pva.checkpoint import check_model_file  # builds the network it describes (on the meta device first)

    check_model_file(path, flag)
