"""WHAM ``wham_output.pkl`` reader.

What WHAM's demo writes (``joblib.dump``; parsed by :func:`htd_refine.core.safe_pickle.safe_joblib_load`,
which needs no joblib and refuses object arrays): a
dict keyed by person track id, each holding

* ``pose (N,72)``, ``trans (N,3)``: SMPL parameters in the **camera frame** (OpenCV),
  ``pose[:, :3]`` = global orientation, ``trans`` = SMPL translation parameter;
* ``pose_world (N,72)``, ``trans_world (N,3)``: the same motion in WHAM's gravity-aligned
  **y-up** world (metres);
* ``betas (N,10)`` (averaged here), ``frame_ids (N,)`` video frame indices, ``verts`` (ignored).

Beside it, ``tracking_results.pth`` (``torch.save``; read with ``weights_only=True`` plus
NumPy arrays) holds per track ``frame_id (N,)`` and ``keypoints (N,17,3)`` COCO-17
``[x, y, conf]`` full-image pixels, used when present. WHAM saves no camera: the
extrinsics follow in closed form from world vs camera roots (as for GVHMR). WHAM saves
no intrinsics either; its demo assumes a focal length of the image diagonal, which is
what is used here, from the size of a video beside the output (or ``image_size``), else
1920×1080 with a warning. Family ``smpl``; 30 fps (WHAM's default).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...conventions import CAMERA_FROM_ROOTS as FROM_ROOTS
from ...core.errors import InputError
from ...core.geometry import extrinsics_from_roots
from ...core.safe_pickle import UnsafePickleError, safe_joblib_load
from ..gaps import fill_gaps
from ..npz import default_camera
from ..probe import image_size_near, load_torch
from ..tracks import make_sequence, select_track
from ..units import centimetre_scale
from ..validate import as_array, check_lengths, check_min_frames, frame_ids_or_none, warn_note

FPS = 30.0
FAMILY = "smpl"


def load_wham_pickle(path) -> dict:
    """The dict in a ``joblib.dump`` (or plain pickle) WHAM file, parsed without joblib and without running code."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a WHAM output file (wham_output.pkl)")
    try:
        obj = safe_joblib_load(path)
    except UnsafePickleError as e:
        why = str(e)[len(str(path)) + 2:] if str(e).startswith(f"{path}: ") else str(e)
        raise InputError(f"{path}: refusing to load WHAM output: {why}") from None
    except (ValueError, OSError) as e:  # truncated, empty, random bytes, bad compressed data
        msg = str(e)
        msg = msg[len(str(path)) + 2:] if msg.startswith(f"{path}: ") else msg
        raise InputError(f"{path}: not a readable WHAM output ({msg})") from None
    if not isinstance(obj, dict):
        raise InputError(f"{path}: expected a dict of tracks, got {type(obj).__name__}")
    return obj


def read_wham(path, *, track=None, body=None, fps: float = FPS, image_size=None, long_gaps: str = "longest"):
    """Read WHAM output (``wham_output.pkl`` or its folder) as a MotionSequence.

    track: track id (a key of the pickle); None = the longest track.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "wham_output.pkl"
    notes: list[str] = []
    data = load_wham_pickle(path)
    lengths = {k: _info(v)["frames"] for k, v in data.items()}
    k = select_track(path, lengths, track)
    d = data[k]
    if not isinstance(d, dict):
        raise InputError(f"{path}: track {k!r} is a {type(d).__name__}, expected a dict")
    if lengths[k] == 0:
        raise InputError(f"{path}: empty track {k!r} (field '[{k}].frame_ids' is missing, empty or not numeric)")
    pose_c, trans_c, pose_w, trans_w, betas, frames = _track_arrays(path, k, d)

    s = centimetre_scale(path, notes, trans_w, trans_c, fps)
    trans_c, trans_w = trans_c * s, trans_w * s

    kp, tr_file = _tracker_keypoints(path, k, frames, notes)
    lin = {"trans_c": trans_c, "trans_w": trans_w}
    if kp is not None:
        lin["kp"] = kp
    frames, rot, lin = fill_gaps(
        path,
        frames,
        {"pose_c": pose_c.reshape(-1, 24, 3), "pose_w": pose_w.reshape(-1, 24, 3)},
        lin,
        notes,
        long_gaps=long_gaps,
    )
    T = frames.size
    pose_c, pose_w = rot["pose_c"], rot["pose_w"]
    trans_c, trans_w = lin["trans_c"], lin["trans_w"]
    if np.abs(pose_c[:, 1:] - pose_w[:, 1:]).max() > 1e-3:
        warn_note(notes, f"{path}: camera and world body poses differ; the world pose is used")
    betas = None if betas is None else betas.reshape(-1, betas.shape[-1]).mean(0)
    body = default_body(FAMILY, body)
    J0 = rest_pelvis(body, betas)
    R, t = extrinsics_from_roots(pose_w[:, 0], trans_w, pose_c[:, 0], trans_c, J0)
    notes.append("extrinsics recovered in closed form from world vs camera root parameters")
    image_size = _image_size(path, image_size, notes)
    K = default_camera(T, image_size or (1920, 1080))[2]
    meta = {
        "format": "wham",
        "camera": FROM_ROOTS,
        "track": k,
        "frames": frames,
        "world": "gravity-aligned, y up (WHAM)",
        "tracks": {kk: _info(v) for kk, v in data.items()},
    }
    if kp is not None:
        meta["kp2d_source"] = str(tr_file)
    return make_sequence(
        path,
        go_w=pose_w[:, 0],
        body_pose=pose_w[:, 1:].reshape(T, 69),
        transl_w=trans_w,
        R_w2c=R,
        t_w2c=t,
        K=K,
        fps=fps,
        family=FAMILY,
        betas=betas,
        image_size=image_size,
        kp2d=None if kp is None else lin["kp"][..., :2],
        kp2d_conf=None if kp is None else np.clip(lin["kp"][..., 2], 0, 1),
        incam={"global_orient": pose_c[:, 0], "transl": trans_c},
        meta=meta,
        notes=notes,
    )


def _track_arrays(path, k, d):
    """Track ``k``'s camera/world pose and translation, betas and frame ids, checked for length and frames."""
    f = lambda name, shape: as_array(d.get(name), path, f"[{k}].{name}", shape)  # noqa: E731
    pose_c, trans_c = f("pose", (None, 72)), f("trans", (None, 3))
    pose_w, trans_w = f("pose_world", (None, 72)), f("trans_world", (None, 3))
    betas = f("betas", (None, None)) if d.get("betas") is not None else None
    frames = (f("frame_ids", (None,)) if d.get("frame_ids") is not None else np.arange(pose_w.shape[0])).astype(
        np.int64
    )
    check_lengths(
        path,
        **{
            f"[{k}].pose": pose_c,
            f"[{k}].trans": trans_c,
            f"[{k}].pose_world": pose_w,
            f"[{k}].trans_world": trans_w,
            f"[{k}].frame_ids": frames,
            **({f"[{k}].betas": betas} if betas is not None and betas.shape[0] > 1 else {}),
        },
    )
    check_min_frames(pose_w.shape[0], path, f"[{k}].pose_world")
    return pose_c, trans_c, pose_w, trans_w, betas, frames


def _tracker_keypoints(path, k, frames, notes):
    """COCO-17 keypoints ``(T,17,3)`` from ``tracking_results.pth`` beside ``path`` (or None) and that file's path."""
    # 2D keypoints from the tracker, matched by frame index.
    kp = None
    tr_file = path.parent / "tracking_results.pth"
    if tr_file.exists():
        tr = load_torch(tr_file, "WHAM tracking results")
        t = tr.get(k, tr.get(str(k))) if isinstance(tr, dict) else None
        if isinstance(t, dict) and t.get("keypoints") is not None:
            kps = as_array(t["keypoints"], tr_file, f"[{k}].keypoints", (None, 17, 3))
            fid = as_array(t.get("frame_id", np.arange(kps.shape[0])), tr_file, f"[{k}].frame_id", (None,)).astype(
                np.int64
            )
            check_lengths(tr_file, keypoints=kps, frame_id=fid)
            lut = {int(v): i for i, v in enumerate(fid)}
            kp = np.zeros((frames.size, 17, 3))
            hit = np.array([int(v) in lut for v in frames])
            kp[hit] = kps[[lut[int(v)] for v in frames[hit]]]
            if not hit.all():
                notes.append(f"{tr_file.name}: no keypoints for {int((~hit).sum())} frame(s); confidence 0 there")
    return kp, tr_file


def _image_size(path, image_size, notes):
    """The given image size, else the size of a video beside the output, else None (with a warning note)."""
    if image_size is None:
        found = image_size_near(path.parent)
        if found:
            image_size = found[0]
            notes.append(f"image size {image_size[0]}x{image_size[1]} from {Path(found[1]).name}")
        else:
            warn_note(
                notes,
                f"{path}: WHAM saves no intrinsics or image size; assuming 1920x1080 "
                "and WHAM's default focal length (image diagonal); pass image_size",
            )
    return image_size


def _info(v) -> dict:
    if not isinstance(v, dict):
        return {"frames": 0}
    fr = frame_ids_or_none(v["frame_ids"]) if "frame_ids" in v else None
    if fr is None and "frame_ids" not in v:
        tr = v.get("trans")
        fr = np.arange(np.shape(tr)[0]) if hasattr(tr, "shape") and np.ndim(tr) >= 1 else None
    if fr is None or fr.size == 0:
        return {"frames": 0}
    return {"frames": int(fr.size), "first": int(fr.min()), "last": int(fr.max())}
