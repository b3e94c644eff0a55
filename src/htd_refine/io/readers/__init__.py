"""Readers of what HMR methods write, each returning a :class:`~htd_refine.sequence.MotionSequence`.

======== ============================================= ====== ===========================================
format   what to pass                                  family world
======== ============================================= ====== ===========================================
gvhmr    ``hmr4d_results.pt`` or its folder            smplx  gravity-aligned, y up
tram     TRAM output folder, ``camera.npy`` or a track smpl   gravity-aligned, y up (``world_cam_R/T``)
wham     ``wham_output.pkl`` or its folder             smpl   gravity-aligned, y up
human3r  folder with ``smpl/%06d.npz`` (or one npz)    smplx  the first camera, not gravity-aligned
npz      the project's generic npz                     any    as written
======== ============================================= ====== ===========================================

Every sequence has world parameters, world-to-camera extrinsics, intrinsics, fps,
2D keypoints where the method saved them, and ``meta`` with ``source``, ``format``,
``track`` (the person read), ``tracks`` (id → ``{"frames", "first", "last"}``), ``frames``
(video frame index of each sample), ``world`` (which world frame), ``notes`` and
``incam`` = ``{"global_orient", "transl"}`` (camera-frame parameters) where present.
The reader modules' docstrings state each method's conventions.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ...core.errors import InputError

FORMATS = ("gvhmr", "tram", "wham", "human3r", "npz")

__all__ = ["FORMATS", "detect_format", "read_input", "read_all_tracks", "InputError"]


def _npz_keys(path: Path) -> set:
    try:  # our own handle: np.load leaks its file when the zip is truncated (a ResourceWarning in every note)
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            return set(z.files)
    except Exception:
        return set()


def detect_format(path) -> str:
    """Which reader handles ``path`` (a file or folder): one of :data:`FORMATS`; else :class:`InputError`."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "hmr4d_results.pt").exists():
            return "gvhmr"
        if (p / "wham_output.pkl").exists():
            return "wham"
        if (p / "camera.npy").exists() or (p / "hps").is_dir() or any(p.glob("hps_track_*.npy")):
            return "tram"
        smpl = p / "smpl" if (p / "smpl").is_dir() else p
        first = next(iter(sorted(smpl.glob("*.npz"))), None)
        if first is not None and {"rotvec", "cam2world"} <= _npz_keys(first):
            return "human3r"
        raise InputError(f"{p}: folder holds no known HMR output (hmr4d_results.pt, wham_output.pkl, "
                         "camera.npy + hps/, smpl/%06d.npz)")
    name, suf = p.name.lower(), p.suffix.lower()
    if name == "hmr4d_results.pt" or (suf in (".pt", ".pth") and "hmr4d" in name):
        return "gvhmr"
    if name == "camera.npy" or name.startswith("hps_track_"):
        return "tram"
    if suf == ".pkl":
        return "wham"
    if suf == ".npz":
        keys = _npz_keys(p)
        if {"rotvec", "cam2world"} <= keys:
            return "human3r"
        if "global_orient" in keys:
            return "npz"
        if not keys:
            raise InputError(f"{p}: not a readable npz file")
        raise InputError(f"{p}: npz with fields {sorted(keys)[:8]} is neither the project's format "
                         "(global_orient, body_pose, transl) nor Human3R's (rotvec, cam2world)")
    if suf in (".pt", ".pth"):
        return "gvhmr"
    raise InputError(f"{p}: cannot tell the format from the name; pass format= one of {FORMATS}")


def read_input(path, format: str = "auto", track=None, *, body=None, fps: Optional[float] = None,
               image_size=None, long_gaps: str = "longest"):
    """Read any supported HMR output as a :class:`~htd_refine.sequence.MotionSequence`.

    path: file or folder. format: "auto" (:func:`detect_format`) or one of :data:`FORMATS`.
    track: person to read where a file has several (None = the longest; see ``meta['tracks']``).
    body: body whose rest pelvis/FK converts root parameters (default ``SkeletonBody(family)``).
    fps: override the method's frame rate (all four default to 30).
    image_size: (width, height) px; for Human3R the original video size (``--orig-size``).
    long_gaps: frame gaps > 5 frames: "longest" keeps the longest gap-free segment, "refuse" errors.
    """
    from ..validate import check_fps, check_image_size

    if fps is not None:
        fps = check_fps(fps, f"{path}: option --fps", "fps")
    image_size = check_image_size(image_size, f"{path}: option --orig-size", "image_size")
    fmt = detect_format(path) if format in (None, "auto") else format.lower()
    kw = {} if fps is None else {"fps": float(fps)}
    if fmt == "gvhmr":
        from .gvhmr import read_gvhmr

        if track not in (None, 0, "0"):
            raise InputError(f"{path}: GVHMR output holds one person (track 0), got track={track!r}")
        return read_gvhmr(path, body=body, image_size=image_size, **kw)
    if fmt == "tram":
        from .tram import read_tram

        return read_tram(path, track=track, body=body, image_size=image_size, long_gaps=long_gaps, **kw)
    if fmt == "wham":
        from .wham import read_wham

        return read_wham(path, track=track, body=body, image_size=image_size, long_gaps=long_gaps, **kw)
    if fmt == "human3r":
        from .human3r import read_human3r

        return read_human3r(path, track=track, body=body, orig_size=image_size, long_gaps=long_gaps, **kw)
    if fmt == "npz":
        from ..npz import load_sequence_npz

        seq = load_sequence_npz(path)
        if fps is not None:
            seq.fps = float(fps)
        seq.meta.setdefault("notes", [])
        return seq
    raise InputError(f"{path}: unknown format {format!r}; expected auto or one of {FORMATS}")


def read_all_tracks(path, format: str = "auto", *, min_frames: int = 4, **kw) -> list:
    """Every person track of an input, the longest first (``meta['tracks']`` of the first read).

    Keyword arguments as :func:`read_input` (``track`` excluded). Tracks shorter than
    ``min_frames`` (too short to refine) are left out, with a note on the first sequence.
    """
    first = read_input(path, format=format, track=None, **kw)
    tracks = first.meta.get("tracks") or {}
    out, skipped = [first], []
    for k in sorted(tracks, key=lambda k: -int((tracks[k] or {}).get("frames", 0))):
        if k == first.meta.get("track"):
            continue
        if int((tracks[k] or {}).get("frames", 0)) < min_frames:
            skipped.append(k)
            continue
        out.append(read_input(path, format=format, track=k, **kw))
    if skipped:
        first.meta.setdefault("notes", []).append(f"tracks {skipped} have fewer than {min_frames} frames; left out")
    return out
