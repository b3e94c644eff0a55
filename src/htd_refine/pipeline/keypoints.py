"""2D keypoints from the input's video for a refine job (``--video``, ``--keypoints-from``).

Inputs keep their own keypoints unless ``keypoints_from == "video"``; the others get them from the
video (BlazePose, :mod:`htd_refine.detect.keypoints`; all people in one decoding pass).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from .options import PathLike

VIDEO_SUFFIXES = (".mp4", ".mov", ".m4v", ".mkv", ".avi", ".webm")


def find_video(inp) -> Path:
    """The video beside an HMR output (a file or folder), for ``--video auto``; else :class:`InputError`."""
    from ..core.errors import InputError

    p = Path(inp)
    folders = [p] if p.is_dir() else [p.parent]
    folders.append(folders[0].parent)
    for d in folders:
        if not d.is_dir():
            continue
        vids = sorted(f for f in d.iterdir() if f.is_file() and f.suffix.lower() in VIDEO_SUFFIXES)
        if vids:
            pref = [f for f in vids if f.stem.endswith("input_video")]  # GVHMR's name
            return (pref or vids)[0]
    raise InputError(f"{inp}: --video auto found no video ({', '.join(VIDEO_SUFFIXES)}) beside the input; "
                     "pass --video PATH")


def _own(seq) -> dict:
    if seq.kp2d is None:
        return {"keypoints": "none"}
    return {"keypoints": "input", "file": seq.meta.get("kp2d_source")}


def keypoints_from_video(seqs, inp: PathLike, video: Optional[PathLike] = None, mode: str = "auto", body=None,
                         progress: bool = True, log: Callable[[str], None] = lambda s: None):
    """``(sequences, reports)``: the sequences of input ``inp`` with keypoints from ``video`` where ``mode`` asks.

    ``seqs`` is one sequence or a list (then the reports are a list too). Each report says where the
    keypoints came from (``{"keypoints": "input" | "video" | "none", ...}``).
    """
    from ..core.errors import InputError

    spec, mode = video, mode or "auto"
    single = not isinstance(seqs, (list, tuple))
    seqs = [seqs] if single else list(seqs)
    if mode == "video" and not spec:
        raise InputError(f"{inp}: --keypoints-from video needs --video VIDEO (or --video auto)")
    need = [i for i, s in enumerate(seqs) if spec and mode != "input" and (mode == "video" or s.kp2d is None)]
    infos = [_own(s) for s in seqs]
    if need:
        video = find_video(inp) if str(spec).lower() == "auto" else Path(spec)
        from ..detect.keypoints import keypoints_for_sequences

        try:
            res = keypoints_for_sequences([seqs[i] for i in need], video, body, progress=progress, log=log)
        except ImportError as e:
            raise InputError(f"{video}: cannot detect keypoints: {e}") from None
        for i, r in zip(need, res):
            s = seqs[i]
            if r.info["detected_frames"] == 0:
                if s.kp2d is None and len(seqs) == 1:  # nothing to refine against: an error naming the video
                    raise InputError(f"{video}: no person detected in any of the {r.info['frames']} frames of "
                                     f"{inp}'s motion; check that --video is this input's video (without "
                                     "--video the motion is refined with smoothness terms only)")
                log(f"warning: {video.name}: person {s.meta.get('track', i)} not found in any of its "
                    f"{r.info['frames']} "
                    "frames; it keeps " + ("its own keypoints" if s.kp2d is not None else "no keypoints"))
                infos[i] = {**_own(s), "video": str(video), "video_detected_frames": 0}
                continue
            if r.info["detected_frames"] < 0.5 * r.info["frames"]:
                log(f"warning: {video.name}: person {s.meta.get('track', i)} found in only {r.info['detected_frames']}/"
                    f"{r.info['frames']} frames; the others have confidence 0")
            meta = {**s.meta, "kp2d_source": f"video {video} ({r.info['detector']}, map {r.info['map']})"}
            seqs[i] = s.replace(kp2d=r.kp2d, kp2d_conf=r.kp2d_conf, meta=meta)
            infos[i] = {"keypoints": "video", **r.info}
    elif spec and mode != "input":
        log(f"note: the input has its own 2D keypoints ({seqs[0].meta.get('kp2d_source', 'input')}); "
            "pass --keypoints-from video to detect them in the video instead")
    return (seqs[0], infos[0]) if single else (seqs, infos)


def describe(info: dict) -> str:
    """One line for the refine output: where the keypoints came from."""
    k = info.get("keypoints")
    if k == "video":
        cached = "; cached" if info.get("cached") else ""
        return (f"keypoints: from the video {Path(info['video']).name} ({info['detector']}; "
                f"boxes from {info['boxes']}; person found in {info['detected_frames']}/{info['frames']} frames"
                f"{cached})")
    if k == "input":
        return f"keypoints: the input's own ({info.get('file') or 'input'})"
    return "keypoints: none"
