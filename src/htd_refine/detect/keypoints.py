"""Video keypoints for HMR inputs: boxes from the input, COCO-17 for each person, the keypoints file.

Boxes (which crop each person's BlazePose sees), best first:

1. ``seq.meta['bbx_xys']`` (GVHMR's ``preprocess_bbx.pt``: centre x, centre y, side px);
2. TRAM's ``tracks.npy`` beside its ``hps/`` folder (``det_box`` x1, y1, x2, y2 of each
   detection; TRAM writes ``hps_track_<k>`` for its k-th *longest* track, matched the same way);
   WHAM's ``tracking_results.pth`` beside its output (``bbox`` = cx, cy, side/200 per ``frame_id``);
3. the HMR's own motion projected through its camera: the box of the projected COCO-17
   joints, side = :data:`PROJECTED_ENLARGE` × their larger extent (GVHMR's ``bbx_xys`` measure
   1.42-1.46× the ViTPose keypoint extent on the two demos), smoothed over
   :data:`BOX_SMOOTH_S`. Works for every format with a camera (WHAM, TRAM, Human3R).

Keypoints file (``htd-refine keypoints``; one file for all people, person axis first):

===============  ==============  ===================================================
field            shape           meaning
===============  ==============  ===================================================
kp2d             (P,T,17,2)      COCO-17 px (full image), 0 where not detected
                                 (landmarks smoothed over ``LANDMARK_SMOOTH_S``, then mapped)
kp2d_conf        (P,T,17)        confidence in [0,1], 0 where not detected
landmarks        (P,T,33,4)      raw BlazePose x px, y px, visibility, presence
detected         (P,T) bool      BlazePose found the person in its crop
boxes            (P,T,3)         crop boxes cx, cy, side px (NaN: none)
person_ids       (P,)            track ids (the input's ``--track`` ids)
frames           (T,)            video frame index of each row
fps, image_size  ()  (2,)        the video's real frame rate and upright (w, h)
detector, map    str             detector version, COCO map version
===============  ==============  ===================================================
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..core.errors import InputError
from .coco_map import CocoMap, load_coco_map
from .extract import PersonBoxes, VideoLandmarks, extract_landmarks

PROJECTED_ENLARGE = 1.45
BOX_SMOOTH_S = 0.1
#: Temporal Gaussian σ (seconds) on the landmarks before the map: 1 frame at 30 fps.
#: BlazePose on moving crops (static-image mode) is about twice as jerky as ViTPose-H
#: (mean 2D acceleration 2.4/3.0 against 1.2/1.4 px/frame² on the two GVHMR demos); MediaPipe's
#: own video mode smooths its landmarks too. σ = 1 frame brings it to 0.7/0.8 px/frame² with
#: PCK@10 against ViTPose unchanged or better (88.8 → 89.0 %, 88.9 → 89.7 %, map fitted on both).
LANDMARK_SMOOTH_S = 1.0 / 30.0


def smooth_landmarks(
    landmarks: np.ndarray, detected: np.ndarray, fps: float, sigma_s: float = LANDMARK_SMOOTH_S
) -> np.ndarray:
    """Landmarks (P,T,33,4) with x, y low-passed over time within each run of detected frames (gaps stay gaps)."""
    out = np.array(landmarks, np.float32, copy=True)
    sig = float(sigma_s) * float(fps)
    if sig <= 0:
        return out
    for p in range(out.shape[0]):
        det = np.asarray(detected[p], bool)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], det.astype(np.int8), [0]))))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= 3:
                out[p, a:b, :, :2] = gaussian_filter1d(
                    out[p, a:b, :, :2].astype(np.float64), sig, axis=0, mode="nearest"
                )
    return out


def project_coco17(seq, body=None) -> np.ndarray:
    """The sequence's own COCO-17 joints projected through its camera, (T,17,2) px."""
    import torch

    from ..body import SkeletonBody, pose_sequence
    from ..conventions import project, world_to_camera

    body = body or SkeletonBody(family=seq.family)
    out = pose_sequence(body, seq)
    d = seq.torch(dtype=out.coco17.dtype, device=out.coco17.device)
    with torch.no_grad():
        Jc = world_to_camera(out.coco17, d["R_w2c"], d["t_w2c"])
        return project(Jc, d["K"]).cpu().numpy().astype(np.float64)


def boxes_from_points(
    pts: np.ndarray, fps: float, enlarge: float = PROJECTED_ENLARGE, smooth_s: float = BOX_SMOOTH_S
) -> np.ndarray:
    """(T,3) square boxes (cx, cy, side px) around points (T,N,2), smoothed over ``smooth_s`` seconds."""
    lo, hi = pts.min(1), pts.max(1)
    c = 0.5 * (lo + hi)
    side = enlarge * (hi - lo).max(-1)
    sig = smooth_s * fps
    if sig > 0 and len(c) > 1:
        c, side = gaussian_filter1d(c, sig, axis=0, mode="nearest"), gaussian_filter1d(side, sig, mode="nearest")
    return np.concatenate((c, side[:, None]), -1)


def _tram_boxes(seq) -> Optional[np.ndarray]:
    """Boxes (T,3) from TRAM's tracks.npy for this sequence's track, or None."""
    tf = seq.meta.get("track_file")
    if seq.meta.get("format") != "tram" or not tf:
        return None
    p = Path(tf)
    folder = p.parent.parent if p.parent.name == "hps" else p.parent
    f = folder / "tracks.npy"
    if not f.exists():
        return None
    try:
        from ..core.safe_pickle import load_npy_pickled

        tracks = load_npy_pickled(f)
        trks = sorted(tracks.values(), key=len, reverse=True)  # TRAM: hps_track_k = k-th longest
        trk = trks[int(seq.meta["track"])]
        fr = np.array([int(t["frame"]) for t in trk])
        xyxy = np.stack([np.asarray(t["det_box"], np.float64).reshape(-1)[:4] for t in trk])
    except Exception:
        return None  # not the layout we know: fall back to the projected body
    lut = {int(v): i for i, v in enumerate(fr)}
    frames = np.asarray(seq.meta.get("frames", np.arange(seq.num_frames)))
    if not all(int(v) in lut for v in frames):
        return None
    b = xyxy[[lut[int(v)] for v in frames]]
    c = 0.5 * (b[:, :2] + b[:, 2:])
    side = 1.2 * (b[:, 2:] - b[:, :2]).max(-1)
    return np.concatenate((c, side[:, None]), -1)


def _wham_boxes(seq) -> Optional[np.ndarray]:
    """Boxes (T,3) from WHAM's tracking_results.pth (``bbox`` = cx, cy, side / 200 per ``frame_id``), or None."""
    if seq.meta.get("format") != "wham" or not seq.meta.get("source"):
        return None
    f = Path(seq.meta["source"]).parent / "tracking_results.pth"
    if not f.exists():
        return None
    try:
        from ..io.probe import load_torch

        tr = load_torch(f, "WHAM tracking results")
        k = seq.meta.get("track")
        t = tr.get(k, tr.get(str(k))) if isinstance(tr, dict) else None
        bb = np.asarray(t["bbox"], np.float64).reshape(-1, 3)
        fid = np.asarray(t.get("frame_id", np.arange(bb.shape[0])), np.int64).reshape(-1)
    except Exception:
        return None  # not the layout we know: fall back to the projected body
    lut = {int(v): i for i, v in enumerate(fid)}
    frames = sample_frames(seq)
    if bb.shape[0] != fid.shape[0] or not all(int(v) in lut for v in frames):
        return None
    b = bb[[lut[int(v)] for v in frames]]
    return np.concatenate((b[:, :2], 200.0 * b[:, 2:3]), -1)  # WHAM: side = scale × 200 px


def boxes_for_sequence(seq, body=None) -> tuple[np.ndarray, str]:
    """Crop boxes (T,3) cx, cy, side px for each sample of ``seq`` and where they came from."""
    T = seq.num_frames
    b = seq.meta.get("bbx_xys")
    if b is not None and np.asarray(b).shape == (T, 3):
        return np.asarray(b, np.float64), "bbx_xys (GVHMR preprocess_bbx.pt)"
    b = seq.meta.get("bbx_xyxy")
    if b is not None and np.asarray(b).shape == (T, 4):
        b = np.asarray(b, np.float64)
        return np.concatenate(
            (0.5 * (b[:, :2] + b[:, 2:]), 1.2 * (b[:, 2:] - b[:, :2]).max(-1, keepdims=True)), -1
        ), "bbx_xyxy"
    tb = _tram_boxes(seq)
    if tb is not None:
        return tb, "TRAM tracks.npy det_box"
    wb = _wham_boxes(seq)
    if wb is not None:
        return wb, "WHAM tracking_results.pth bbox"
    pts = project_coco17(seq, body)
    if not np.isfinite(pts).all():
        raise InputError(
            f"{seq.meta.get('source', 'input')}: the motion projects behind the camera; "
            "cannot place a crop box (pass a keypoints file instead)"
        )
    return boxes_from_points(pts, seq.fps), "the input's motion projected through its camera"


def sample_frames(seq) -> np.ndarray:
    fr = seq.meta.get("frames")
    fr = np.arange(seq.num_frames) if fr is None else np.asarray(fr, np.int64).reshape(-1)
    if fr.shape[0] != seq.num_frames:
        fr = np.arange(seq.num_frames)
    return fr


@dataclass
class SequenceKeypoints:
    """COCO-17 from the video for one sequence: kp2d (T,17,2) px, kp2d_conf (T,17), and where they came from."""

    kp2d: np.ndarray
    kp2d_conf: np.ndarray
    detected: np.ndarray
    boxes: np.ndarray
    info: dict = field(default_factory=dict)


def keypoints_for_sequences(
    seqs: Sequence,
    video,
    body=None,
    progress: bool = True,
    cache: bool = True,
    coco_map: Optional[CocoMap] = None,
    log: Callable[[str], None] = lambda s: None,
    detector_factory=None,
) -> list[SequenceKeypoints]:
    """Detect every sequence's person in ``video`` (one decoding pass for all) and map to COCO-17.

    Each sequence's ``meta['frames']`` (video frame of each sample) says where to look; a video
    shorter than the motion, or with another frame rate, is an :class:`InputError`.
    """
    from ..io.video import open_video

    video = Path(video)
    reader = open_video(video)
    coco_map = coco_map or load_coco_map()
    people, frame_lists, sources = [], [], []
    for i, seq in enumerate(seqs):
        fr = sample_frames(seq)
        src = seq.meta.get("source", "input")
        if fr.max() >= reader.num_frames:
            raise InputError(
                f"{video}: the video has {reader.num_frames} frames but {src} has motion up to frame "
                f"{int(fr.max())}; is it the video this motion came from?"
            )
        if abs(reader.fps - float(seq.fps)) > 0.01 * float(seq.fps):
            raise InputError(
                f"{video}: the video runs at {reader.fps:g} fps, {src} at {float(seq.fps):g} fps; "
                "pass --fps to the input or the matching video"
            )
        frame_lists.append(fr)
    start = int(min(f.min() for f in frame_lists))
    stop = int(max(f.max() for f in frame_lists)) + 1
    for i, (seq, fr) in enumerate(zip(seqs, frame_lists)):
        b, why = boxes_for_sequence(seq, body)
        full = np.full((stop - start, 3), np.nan)
        full[fr - start] = b
        people.append(
            PersonBoxes(int(seq.meta.get("track", i) if not isinstance(seq.meta.get("track"), str) else i), full, why)
        )
        sources.append(why)
    res = extract_landmarks(
        video,
        people,
        start=start,
        stop=stop,
        progress=progress,
        cache=cache,
        log=log,
        detector_factory=detector_factory,
    )
    kp, conf = coco_map.apply(smooth_landmarks(res.landmarks, res.detected, res.fps), res.detected)
    out = []
    for i, fr in enumerate(frame_lists):
        rows = fr - start
        det = res.detected[i, rows]
        out.append(
            SequenceKeypoints(
                kp2d=kp[i, rows],
                kp2d_conf=conf[i, rows],
                detected=det,
                boxes=res.boxes[i, rows],
                info={
                    "video": str(video),
                    "detector": res.detector,
                    "map": coco_map.version,
                    "boxes": sources[i],
                    "detected_frames": int(det.sum()),
                    "frames": int(len(rows)),
                    "cached": res.cached,
                    "seconds": res.seconds,
                },
            )
        )
    return out


def save_keypoints_npz(path, res: VideoLandmarks, coco_map: Optional[CocoMap] = None) -> Path:
    """Write the keypoints file (layout in the module docstring) atomically."""
    from ..io.atomic import save_npz

    coco_map = coco_map or load_coco_map()
    kp, conf = coco_map.apply(smooth_landmarks(res.landmarks, res.detected, res.fps), res.detected)
    return save_npz(path, kp2d=kp, kp2d_conf=conf, map=np.str_(coco_map.version), **res.arrays())
