"""``htd-refine inspect FILE``: a plain-text summary of an input or output file."""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

WORLD_NOTES = {
    "gvhmr": "world gravity-aligned, y up; SMPL-X; extrinsics not saved (recovered in closed form)",
    "tram": "SMPL; cameras camera-to-world from DROID-SLAM, gravity-aligned with world_cam_R/T when present",
    "wham": "world gravity-aligned, y up; SMPL; no camera saved (recovered in closed form), no intrinsics",
    "human3r": "Human3R world is the first camera, not gravity-aligned; transl was the head joint",
    "npz": "htd-refine generic npz (world y up, camera OpenCV, metres)",
}


def describe(path_or_seq: Union[str, Path, "MotionSequence"], track=None, camera_policy=None, **read_kw) -> str:  # noqa: F821
    """Frames, fps, people/tracks, fields and conventions found, and the reader's notes.

    camera_policy: optional ``f(seq) -> str`` appended to the camera-source line (the inspect
    command passes what refine's default camera policy would do; io does not import the optimizer).
    """
    from ..sequence import MotionSequence
    from .readers import read_input

    if isinstance(path_or_seq, MotionSequence):
        seq = path_or_seq
    else:
        import warnings

        with warnings.catch_warnings():  # the warnings are repeated in the notes below
            warnings.simplefilter("ignore")
            seq = read_input(path_or_seq, track=track, **read_kw)
    m = seq.meta
    fmt = m.get("format", "?")
    T = seq.num_frames
    lines = [f"{m.get('source', '<sequence>')}", f"  format: {fmt}  ({WORLD_NOTES.get(fmt, '')})"]
    frames = m.get("frames")
    span = f", video frames {int(frames[0])}..{int(frames[-1])}" if frames is not None and len(frames) else ""
    lines.append(f"  frames: {T} at {seq.fps:g} fps ({T / seq.fps:.2f} s){span}")
    tracks = m.get("tracks") or {}
    if tracks:
        lines.append(f"  people/tracks: {len(tracks)}; read track {m.get('track')!r}")
        for k, info in tracks.items():
            if isinstance(info, dict) and info.get("frames"):
                lines.append(f"    track {k}: {info['frames']} frames ({info.get('first')}..{info.get('last')})")
            else:
                lines.append(f"    track {k}: empty")
    lines.append(f"  world: {m.get('world', 'y up, gravity-aligned (project convention)')}")
    lines.append(f"  body: family {seq.family}, body_pose {seq.body_pose.shape[1]} values/frame, "
                 f"betas {'none' if seq.betas is None else np.size(seq.betas)}")
    tr = np.asarray(seq.transl)
    lines.append(f"  root travel: {float(np.linalg.norm(tr[-1] - tr[0])):.2f} m end to end, "
                 f"path {float(np.linalg.norm(np.diff(tr, axis=0), axis=-1).sum()):.2f} m")
    lines += _camera_lines(seq, m, T, camera_policy)
    lines.append(f"  image size: {'unknown' if seq.image_size is None else '%dx%d px' % tuple(seq.image_size)}")
    if seq.kp2d is not None:
        conf = np.asarray(seq.kp2d_conf)
        lines.append(
            f"  2D keypoints: COCO-17, mean confidence {float(conf.mean()):.2f}"
            + (f" (from {Path(m['kp2d_source']).name})" if m.get("kp2d_source") else "")
        )
    else:
        lines.append("  2D keypoints: none")
    lines += _refined_lines(Path(str(m.get("source", ""))))
    extra = [k for k in ("incam", "bbx_xyxy") if k in m]
    if extra:
        lines.append(
            f"  also: {', '.join('in-camera parameters' if k == 'incam' else 'bounding boxes' for k in extra)}"
        )
    notes = m.get("notes") or []
    if notes:
        lines.append("  notes:")
        lines += [f"    - {n}" for n in notes]
    return "\n".join(lines)


def _camera_lines(seq, m: dict, T: int, camera_policy) -> list[str]:
    """The ``camera:`` line (static or moving, intrinsics) and the ``camera source:`` line of :func:`describe`."""
    lines: list[str] = []
    from ..conventions import camera_centres

    cam_c = camera_centres(seq.R_w2c, seq.t_w2c)
    moving = float(np.ptp(cam_c, axis=0).max()) if T else 0.0
    static = np.allclose(seq.R_w2c, seq.R_w2c[:1], atol=1e-6) and moving < 1e-6
    lines.append(
        f"  camera: world-to-camera R_w2c/t_w2c, {'static' if static else f'moving (centre spans {moving:.2f} m)'}; "
        f"fx {float(seq.K[0, 0, 0]):.1f} px, principal point ({float(seq.K[0, 0, 2]):.1f}, {float(seq.K[0, 1, 2]):.1f})"
    )
    from ..conventions import CAMERA_FROM_ROOTS, CAMERA_GIVEN, CAMERA_STATIC

    src = m.get("camera") if m.get("camera") in (CAMERA_FROM_ROOTS, CAMERA_GIVEN, CAMERA_STATIC) else CAMERA_GIVEN
    what = {
        CAMERA_FROM_ROOTS: "recovered in closed form from the world and in-camera roots",
        CAMERA_GIVEN: "given by the method or file",
        CAMERA_STATIC: "none in the input (static placeholder)",
    }[src]
    rec = m.get("camera_recorded") or {}
    if rec.get("camera_source"):  # an htd-refine output: say what the file records, then how it is read now
        sig = rec.get("camera_smoothing_sigma_frames") or 0.0
        what = (
            "recorded in the file's camera_source"
            + (f"; low-passed with sigma {sig:g} frames" if sig else "")
            + f" when it was refined; read back as {src}: a later refine keeps this camera as it is"
        )
        src = rec["camera_source"]
    line = f"  camera source: {src} ({what})"
    if camera_policy is not None:
        line += f"; {camera_policy(seq)}"
    lines.append(line)
    return lines


def _refined_lines(path: Path) -> list[str]:
    """What an htd-refine output npz records of its body shape and ground (``shape_source``, ``height_m``,
    ``ground_method``, ``ground_height`` m): ``refine --height`` / ``--ground`` outputs say so; [] for other files."""
    if path.suffix.lower() != ".npz" or not path.is_file():  # a sequence made in memory, or another format
        return []
    try:
        with np.load(path, allow_pickle=False) as z:
            f = {k: z[k] for k in ("shape_source", "height_m", "ground_method", "ground_height", "ground_used")
                 if k in z.files}
    except Exception:  # the reader above already accepted the file; an odd field only loses these lines
        return []
    lines = []
    if "shape_source" in f:
        h = f" (given standing height {float(f['height_m']):.3f} m)" if "height_m" in f else ""
        h = "" if "height" in str(f["shape_source"]) else h
        lines.append(f"  body shape: {f['shape_source']}{h}")
    if "ground_method" in f:
        at = f", height {float(f['ground_height']):.3f} m" if "ground_height" in f else ""
        used = "" if "ground_used" not in f else ("; used" if bool(f["ground_used"]) else "; not used")
        lines.append(f"  ground: {f['ground_method']}{at}{used}")
    return lines
