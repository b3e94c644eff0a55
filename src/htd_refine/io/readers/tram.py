"""TRAM output reader (``camera.npy`` + ``hps/hps_track_<k>.npy``).

What TRAM writes, per video folder:

* ``camera.npy``: ``np.save`` of a dict (a pickle inside an object ``.npy``; read here with
  the restricted unpickler, never ``allow_pickle=True``):

  - ``pred_cam_R (F,3,3)``, ``pred_cam_T (F,3)``: **camera-to-world** of the masked
    DROID-SLAM trajectory, metric scale, world = the **first camera** (OpenCV axes, y down);
  - ``world_cam_R (F,3,3)``, ``world_cam_T (F,3)``: the same cameras rotated into a
    gravity-aligned **y-up** world (TRAM's ``align_cam_to_world``:
    ``world_cam_R = R_wc · pred_cam_R``, ``world_cam_T = R_wc · pred_cam_T`` with ``R_wc`` from
    the estimated pitch/roll and a y/z flip). Our reading: these are still
    **camera-to-world**, ``X_world = world_cam_R · X_cam + world_cam_T``. They are used when
    present; otherwise ``pred_cam_R/T`` with a note that the world is the first camera;
  - ``img_focal`` (scalar, px), ``img_center`` (2,) px.

* ``hps/hps_track_<k>.npy``: a dict per person track: ``pred_rotmat (N,24,3,3)`` SMPL
  rotations in the **camera frame** (joint 0 = global orientation), ``pred_shape (N,10)``,
  ``pred_trans (N,1,3)`` camera-frame SMPL translation, ``frame (N,)`` frame indices.

Conversion (the paper's Sec. 3.1 initialisation, after TRAM): with camera-to-world
``R_c, t_c`` of each frame, ``Γ_w = R_c Γ_c`` and ``τ_w = t_c + R_c(τ_c + J0) − J0``
(``J0`` = rest pelvis of ``body``, default ``SkeletonBody('smpl')``). Betas are averaged
over the track, as TRAM does. Family ``smpl``; 30 fps unless told.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...conventions import CAMERA_GIVEN as GIVEN
from ...conventions import CAMERA_STATIC as STATIC
from ...core.errors import InputError
from ...core.geometry import incam_to_world, invert_rigid, rotvec
from ...core.safe_pickle import UnsafePickleError, load_npy_pickled
from ..gaps import fill_gaps
from ..tracks import make_sequence, select_track, static_camera
from ..units import centimetre_scale
from ..validate import (
    as_array,
    as_scalar,
    as_vectors,
    check_intrinsics,
    check_lengths,
    check_min_frames,
    check_rotations,
    frame_ids_or_none,
    warn_note,
)

FPS = 30.0
FAMILY = "smpl"
_TRACK_RE = re.compile(r"hps_track_(\d+)\.npy$")


def load_npy_dict(path, what: str) -> dict:
    """A dict saved with ``np.save``, read without executing code; errors name the file."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    try:
        obj = load_npy_pickled(path)
    except UnsafePickleError as e:
        why = str(e)[len(str(path)) + 2:] if str(e).startswith(f"{path}: ") else str(e)
        raise InputError(f"{path}: refusing to load {what}: {why}") from None
    except Exception as e:
        raise InputError(f"{path}: not a readable {what} ({e.__class__.__name__}: {e})") from None
    if not isinstance(obj, dict):
        raise InputError(f"{path}: expected a dict in {what}, got {type(obj).__name__}")
    return obj


def find_tracks(folder: Path) -> dict:
    hps = folder / "hps"
    files = sorted(hps.glob("hps_track_*.npy")) if hps.is_dir() else sorted(folder.glob("hps_track_*.npy"))
    return {int(_TRACK_RE.search(f.name).group(1)): f for f in files if _TRACK_RE.search(f.name)}


def _folder_and_track(path: Path, track):
    """The TRAM output folder of ``path`` and the track to read (a ``hps_track_<k>.npy`` path names it)."""
    if path.is_dir():
        folder = path
    elif path.name.startswith("hps_track_"):
        folder = path.parent.parent if path.parent.name == "hps" else path.parent
        m = _TRACK_RE.search(path.name)
        track = int(m.group(1)) if (m and track is None) else track
    else:
        folder = path.parent
    return folder, track


def read_tram(path, *, track=None, body=None, fps: float = FPS, image_size=None, long_gaps: str = "longest"):
    """Read a TRAM output folder (or its ``camera.npy``, or one ``hps_track_<k>.npy``) as a MotionSequence.

    track: person track id (``k`` in ``hps_track_<k>.npy``); None = the longest track.
    long_gaps: what to do with frame gaps > 5 frames: "longest" segment or "refuse".
    """
    path = Path(path)
    notes: list[str] = []
    folder, track = _folder_and_track(path, track)
    cam_path = folder / "camera.npy"
    files = find_tracks(folder)
    if not files:
        raise InputError(f"{folder}: no TRAM person tracks (hps/hps_track_<k>.npy)")
    hps_all = {k: load_npy_dict(f, "TRAM track file") for k, f in files.items()}
    lengths = {}
    for k, h in hps_all.items():
        lengths[k] = _track_info(h)["frames"]
    k = select_track(folder, lengths, track)
    hp, hfile = hps_all[k], files[k]
    if lengths[k] == 0:
        raise InputError(f"{hfile}: empty track (field 'frame' is missing, empty or not numeric)")

    rotmat_c = as_array(hp.get("pred_rotmat"), hfile, "pred_rotmat", (None, 24, 3, 3))
    shape = as_array(hp.get("pred_shape"), hfile, "pred_shape", (None, None))
    trans = as_vectors(hp.get("pred_trans"), hfile, "pred_trans") if hp.get("pred_trans") is not None \
        else as_array(None, hfile, "pred_trans")
    frames = as_array(hp.get("frame"), hfile, "frame", (None,), dtype=np.float64).astype(np.int64)
    check_lengths(hfile, pred_rotmat=rotmat_c, pred_shape=shape, pred_trans=trans, frame=frames)
    check_min_frames(frames.size, hfile, "frame")
    check_rotations(rotmat_c, hfile, "pred_rotmat")
    s = centimetre_scale(hfile, notes, None, trans, fps)
    trans = trans * s
    pose_c = rotvec(rotmat_c)  # (N,24,3), joint 0 = camera-frame global orientation
    betas = shape.mean(0)

    cam, Rc2w, tc2w, world = _cameras(cam_path, hfile, frames, s, notes)
    # Fill short gaps in camera-frame parameters, then transform (cameras exist for every frame).
    frames, rot, lin = fill_gaps(hfile, frames, {"pose": pose_c}, {"transl": trans}, notes, long_gaps=long_gaps)
    pose_c, trans = rot["pose"], lin["transl"]
    T = frames.size
    body = default_body(FAMILY, body)
    J0 = rest_pelvis(body, betas)
    if cam is not None:
        Rc, tc = Rc2w[frames], tc2w[frames]
        go_w, tr_w = incam_to_world(pose_c[:, 0], trans, Rc, tc, J0)
        R_w2c, t_w2c = invert_rigid(Rc, tc)
    else:
        R_w2c, t_w2c, _ = static_camera(cam_path, T, notes, image_size)
        go_w, tr_w = pose_c[:, 0], trans
    K, image_size = _intrinsics(cam, cam_path, image_size, T, notes)
    meta = {
        "format": "tram",
        "track": k,
        "frames": frames,
        "world": world,
        "track_file": str(hfile),
        "camera": GIVEN
        if cam is not None
        else STATIC,  # camera.npy is a given (SLAM) camera: never smoothed under auto
        "tracks": {kk: _track_info(h) for kk, h in hps_all.items()},
    }
    return make_sequence(
        folder,
        go_w=go_w,
        body_pose=pose_c[:, 1:].reshape(T, 69),
        transl_w=tr_w,
        R_w2c=R_w2c,
        t_w2c=t_w2c,
        K=K,
        fps=fps,
        family=FAMILY,
        betas=betas,
        image_size=image_size,
        incam={"global_orient": pose_c[:, 0], "transl": trans},
        meta=meta,
        notes=notes,
    )


def _cameras(cam_path: Path, hfile, frames: np.ndarray, s: float, notes: list):
    """(camera.npy dict or None, camera-to-world R (F,3,3), t (F,3) in the people's units (×``s``), world
    description) of a TRAM folder; every track frame must have a camera."""
    Rc2w = tc2w = None
    cam = load_npy_dict(cam_path, "TRAM camera file") if cam_path.exists() else None
    if cam is not None:
        if cam.get("world_cam_R") is not None:
            Rc2w = as_array(cam["world_cam_R"], cam_path, "world_cam_R", (None, 3, 3))
            tc2w = as_vectors(cam.get("world_cam_T"), cam_path, "world_cam_T")
            world = "gravity-aligned, y up (TRAM world_cam_R/T)"
        else:
            Rc2w = as_array(cam.get("pred_cam_R"), cam_path, "pred_cam_R", (None, 3, 3))
            tc2w = as_vectors(cam.get("pred_cam_T"), cam_path, "pred_cam_T")
            world = "first camera (TRAM pred_cam_R/T), not gravity-aligned"
            notes.append("TRAM world is the first camera (no world_cam_R/T in camera.npy), not gravity-aligned")
        check_lengths(cam_path, cam_R=Rc2w, cam_T=tc2w)
        check_rotations(Rc2w, cam_path, "world_cam_R" if cam.get("world_cam_R") is not None else "pred_cam_R")
        tc2w = tc2w * s  # same units as the people
        if frames.max() >= Rc2w.shape[0] or frames.min() < 0:
            raise InputError(
                f"{hfile}: field 'frame' indexes frame {int(frames.max())}, {cam_path} has {Rc2w.shape[0]} cameras"
            )
    else:
        world = "camera frame (no camera.npy)"
    return cam, Rc2w, tc2w, world


def _intrinsics(cam, cam_path: Path, image_size, T: int, notes: list):
    """(K (3,3) or (T,3,3) px, image size) from camera.npy's ``img_focal``/``img_center``, else a default focal
    length."""
    if cam is not None and cam.get("img_focal") is not None:
        f = as_scalar(cam["img_focal"], cam_path, "img_focal")
        if cam.get("img_center") is not None:
            cx, cy = (float(v) for v in as_array(cam["img_center"], cam_path, "img_center", (2,)))
        else:
            cx, cy = (image_size[0] / 2, image_size[1] / 2) if image_size else (None, None)
            if cx is None:
                raise InputError(f"{cam_path}: missing field 'img_center' (pass image_size)")
        K = check_intrinsics(np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]], np.float64), cam_path, "img_focal")
        if image_size is None:
            image_size = (int(round(2 * cx)), int(round(2 * cy)))
            notes.append(f"image size {image_size[0]}x{image_size[1]} estimated as twice 'img_center'")
    else:
        from ..npz import default_camera

        K = default_camera(T, image_size or (1920, 1080))[2]
        why = "no 'img_focal'" if cam is not None else "no camera.npy"
        warn_note(notes, f"{cam_path}: {why}; using a default focal length (image diagonal)")
    return K, image_size


def _track_info(h: dict) -> dict:
    fr = frame_ids_or_none(h.get("frame"))
    if fr is None or fr.size == 0:
        return {"frames": 0}
    return {"frames": int(fr.size), "first": int(fr.min()), "last": int(fr.max())}
