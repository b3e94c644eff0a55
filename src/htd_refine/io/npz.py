"""The project's generic npz format for a :class:`~htd_refine.sequence.MotionSequence`.

Fields (see :mod:`htd_refine.conventions` for frames and units):

==================  ===========  ==========================================================
field               shape        meaning
==================  ===========  ==========================================================
global_orient       (T,3)        world root orientation, axis-angle (rad)
body_pose           (T,63|69)    local joint rotations, axis-angle (rad)
transl              (T,3)        world translation of the model origin (m)
betas               (S,)         optional shape coefficients of ``family``
family              str          smpl | smplh | smplx (whose ``transl`` convention)
R_w2c, t_w2c        (T,3,3),(T,3) world-to-camera extrinsics (m); optional: static camera
K                   (T,3,3)|(3,3) intrinsics (px); optional with image_size
fps                 scalar       frames per second (default 30 with a warning)
image_size          (2,)         width, height (px)
kp2d, kp2d_conf     (T,17,2),(T,17) optional COCO-17 keypoints (px) and confidences
==================  ===========  ==========================================================

Outputs of ``refine`` add ``joints_world (T,J,3)``, ``coco17_world (T,17,3)``,
``feet_world (T,4,3)`` in metres.
"""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Union

import numpy as np

from ..conventions import DEFAULT_FPS, world_to_camera
from ..core.errors import InputError
from ..sequence import MotionSequence
from .atomic import save_npz

REQUIRED = ("global_orient", "body_pose", "transl")


def npz_get(data, path, name):
    """``data[name]`` of an open npz as an array; an unreadable member (object array, truncated) is an
    :class:`InputError`."""
    try:
        return np.asarray(data[name])
    except Exception as e:  # object arrays need pickles (refused), a corrupt member, ...
        why = (
            "it holds Python objects (pickles are refused)"
            if "allow_pickle" in str(e)
            else f"{e.__class__.__name__}: {str(e).splitlines()[0][:80] if str(e) else ''}"
        )
        raise InputError(f"{path}: field {name!r} cannot be read ({why})") from None


def _field(data, path, name, ndim=None, last=None):
    from .validate import as_array

    if name not in data:
        raise InputError(f"{path}: missing field {name!r}")
    arr = as_array(npz_get(data, path, name), path, name)
    if ndim is not None and arr.ndim != ndim:
        raise InputError(f"{path}: field {name!r} must have {ndim} dimensions, got shape {tuple(arr.shape)}")
    if last is not None and arr.shape[-1] not in last:
        raise InputError(f"{path}: field {name!r} must end in {last}, got shape {tuple(arr.shape)}")
    return arr


def _text(data, path, name, default):
    if name not in data:
        return default
    v = npz_get(data, path, name)
    if v.dtype.kind not in "US" or v.size != 1:
        raise InputError(f"{path}: field {name!r} must be one string, got dtype {v.dtype} shape {tuple(v.shape)}")
    v = v.reshape(-1)[0]
    v = v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
    if name == "family":
        from ..conventions import check_family

        try:
            check_family(v)
        except ValueError as e:
            raise InputError(f"{path}: field 'family': {e}") from None
    return v


def default_camera(T: int, image_size=(1920, 1080)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A static identity camera with a phone-like focal length (image diagonal)."""
    w, h = image_size
    f = float(np.hypot(w, h))
    K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]], np.float32)
    return np.tile(np.eye(3, dtype=np.float32), (T, 1, 1)), np.zeros((T, 3), np.float32), np.tile(K, (T, 1, 1))


def open_npz(path: Union[str, Path]):
    """``np.load`` without pickles; a missing, truncated or non-npz file is an :class:`InputError`."""
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except Exception as e:  # truncated, not an npz, or object arrays
        raise InputError(f"{path}: not a readable npz file ({e.__class__.__name__}: {e})") from None


def _camera(data, path: Path, T: int, image_size):
    """The npz's camera R_w2c (T,3,3), t_w2c (T,3), K (3,3)|(T,3,3) px, else a static identity one (with a warning)."""
    from .validate import check_rotations

    if "R_w2c" in data:
        R = check_rotations(_field(data, path, "R_w2c", 3), path, "R_w2c")
        t = _field(data, path, "t_w2c", 2, (3,))
        K = _field(data, path, "K")
        if R.shape[0] != T or t.shape[0] != T:
            raise InputError(
                f"{path}: camera fields 'R_w2c'/'t_w2c' have {R.shape[0]}/{t.shape[0]} frames, expected {T}"
            )
    else:
        warnings.warn(f"{path}: no camera ('R_w2c', 't_w2c'); using a static identity camera")
        R, t, K = default_camera(T, image_size or (1920, 1080))
        if "K" in data:
            K = _field(data, path, "K")
    if K.shape not in ((3, 3), (T, 3, 3)):
        raise InputError(f"{path}: field 'K' has shape {tuple(K.shape)}, expected (3,3) or ({T},3,3)")
    return R, t, K


def _recorded_camera(data, path: Path) -> dict:
    """Where an htd-refine output's camera came from (``camera_source``, smoothing); empty for other files."""
    from .validate import as_array

    recorded = {}  # an htd-refine output says where its camera came from (camera_source, smoothing)
    if "camera_source" in data:
        recorded["camera_source"] = _text(data, path, "camera_source", "")
        if "camera_smoothing_sigma_frames" in data:
            sig = as_array(
                npz_get(data, path, "camera_smoothing_sigma_frames"), path, "camera_smoothing_sigma_frames"
            )
            recorded["camera_smoothing_sigma_frames"] = (
                float(np.asarray(sig).reshape(-1)[0]) if np.size(sig) else 0.0
            )
    return recorded


def load_sequence_npz(path: Union[str, Path]) -> MotionSequence:
    """Read and validate a generic npz input (errors name the file and field).

    Goes through the same checks as every HMR reader (:func:`htd_refine.io.validate.check_sequence`)
    and the same centimetre rule (:func:`htd_refine.io.units.centimetre_scale`).
    """
    from .units import centimetre_scale
    from .validate import as_array, check_fps, check_image_size, check_min_frames, check_sequence

    path = Path(path)
    notes: list[str] = []
    with open_npz(path) as data:
        go = _field(data, path, "global_orient", 2, (3,))
        T = go.shape[0]
        check_min_frames(T, path, "global_orient")
        bp = _field(data, path, "body_pose", 2, (63, 69))
        tr = _field(data, path, "transl", 2, (3,))
        for name, arr in (("body_pose", bp), ("transl", tr)):
            if arr.shape[0] != T:
                raise InputError(f"{path}: field {name!r} has {arr.shape[0]} frames, 'global_orient' has {T}")
        if "fps" in data:
            fps = check_fps(as_array(npz_get(data, path, "fps"), path, "fps"), path)
        else:
            warnings.warn(f"{path}: no 'fps' field, assuming {DEFAULT_FPS}")
            fps = DEFAULT_FPS
        image_size = (
            check_image_size(as_array(npz_get(data, path, "image_size"), path, "image_size"), path)
            if "image_size" in data
            else None
        )
        R, t, K = _camera(data, path, T, image_size)
        kp2d = _field(data, path, "kp2d", 3) if "kp2d" in data else None
        conf = _field(data, path, "kp2d_conf", 2) if "kp2d_conf" in data else None
        family = _text(data, path, "family", "smpl")
        source_betas = None  # an htd-refine output whose body shape was estimated keeps the input's own betas
        if "source_betas" in data:
            source_betas = _field(data, path, "source_betas").reshape(-1)
        recorded = _recorded_camera(data, path)
        betas = None
        if "betas" in data:
            b = _field(data, path, "betas")
            betas = b.mean(0) if b.ndim == 2 else b.reshape(-1)
    # the one centimetre rule: world translations and the camera-frame root
    cam_tr = world_to_camera(tr, np.asarray(R, np.float64), np.asarray(t, np.float64))
    s = centimetre_scale(path, notes, tr, cam_tr, fps)
    tr, t = tr * s, np.asarray(t) * s
    try:
        seq = MotionSequence(
            global_orient=go,
            body_pose=bp,
            transl=tr,
            R_w2c=R,
            t_w2c=t,
            K=K,
            fps=fps,
            family=family,
            betas=betas,
            image_size=image_size,
            kp2d=kp2d,
            kp2d_conf=conf,
            meta={
                "source": str(path),
                "format": "npz",
                "notes": notes,
                **({"camera_recorded": recorded} if recorded else {}),
                **({"source_betas": source_betas} if source_betas is not None else {}),
            },
        )
    except ValueError as e:
        raise InputError(f"{path}: {e}" if str(path) not in str(e) else str(e)) from None
    return check_sequence(seq, path)


def sequence_arrays(seq: MotionSequence) -> dict:
    """The npz fields of a sequence (no derived joints)."""
    out = dict(
        global_orient=seq.global_orient,
        body_pose=seq.body_pose,
        transl=seq.transl,
        R_w2c=seq.R_w2c,
        t_w2c=seq.t_w2c,
        K=seq.K,
        fps=np.float64(seq.fps),
        family=np.str_(seq.family),
    )
    if seq.betas is not None:
        out["betas"] = seq.betas
    if seq.image_size is not None:
        out["image_size"] = np.asarray(seq.image_size, np.int64)
    if seq.kp2d is not None:
        out["kp2d"], out["kp2d_conf"] = seq.kp2d, seq.kp2d_conf
    return out


def save_sequence_npz(path: Union[str, Path], seq: MotionSequence, **extra) -> Path:
    """Write a sequence (plus extra arrays such as ``joints_world``) atomically."""
    return save_npz(path, **sequence_arrays(seq), **extra)
