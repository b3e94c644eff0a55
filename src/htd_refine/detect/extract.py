"""Landmarks of every person in every frame of a video, cached beside the video.

:func:`extract_landmarks` decodes the video once (:mod:`htd_refine.io.video`) and runs one
:class:`~htd_refine.detect.blazepose.BlazePose` per person: on a crop around that person's
box where boxes are given, else on the whole frame with BlazePose's own person detection
(one person). The raw 33 landmarks are kept; the COCO-17 map
(:mod:`htd_refine.detect.coco_map`) is applied on top, so a new map never needs a rerun.

Cache: ``<video folder>/.htd_refine_cache/<video name>.<key>.npz`` where ``key`` hashes the
video's content (all of it up to :data:`FULL_HASH_BYTES`; beyond, its size, modification time and
sampled blocks), :data:`DETECTOR_VERSION`, the boxes and the frame range; a folder that cannot be
written (read-only data) falls back to ``$HTD_REFINE_CACHE`` or ``~/.cache/htd_refine/keypoints``.
Written atomically, only after the whole video decoded: a truncated video leaves nothing behind.
A cache entry is an input like any other: one that is not a regular file (a FIFO is never opened),
is far larger than its content needs, or holds wrong shapes, non-finite or implausible landmarks,
or other frames or people is recomputed (and replaced), never trusted.
"""
from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress
from .blazepose import CROP_PX, CROP_SCALE, NUM_LANDMARKS, BlazePose, mediapipe_version

#: Bump whenever what the detector writes changes (crop rule, model, landmark fields).
DETECTOR_VERSION = f"blazepose-full-mp{mediapipe_version()}-crop{CROP_SCALE:g}x{CROP_PX}-v1"
CACHE_ENV = "HTD_REFINE_CACHE"


@dataclass
class PersonBoxes:
    """One person's boxes: ``boxes (T,3)`` = centre x, centre y, side (px) per frame of the range, NaN where absent."""

    person_id: int
    boxes: Optional[np.ndarray]  # None: BlazePose's own person detection on the whole frame
    source: str = ""


@dataclass
class VideoLandmarks:
    """BlazePose landmarks of P people over the frames ``frames`` (T,) of ``video``.

    landmarks (P,T,33,4): x, y (full-image px), visibility, presence; zeros where not detected.
    detected (P,T) bool; boxes (P,T,3) the crop boxes used (NaN: none / own detection).
    """

    landmarks: np.ndarray
    detected: np.ndarray
    boxes: np.ndarray
    person_ids: np.ndarray
    frames: np.ndarray
    fps: float
    image_size: tuple[int, int]
    video: str
    detector: str = DETECTOR_VERSION
    box_sources: list = field(default_factory=list)
    seconds: float = 0.0
    cached: bool = False

    def arrays(self) -> dict:
        return dict(landmarks=self.landmarks, detected=self.detected, boxes=self.boxes, person_ids=self.person_ids,
                    frames=self.frames, fps=np.float64(self.fps), image_size=np.asarray(self.image_size, np.int64),
                    video=np.str_(self.video), detector=np.str_(self.detector),
                    box_sources=np.asarray([str(s) for s in self.box_sources] or [""], dtype=np.str_),
                    seconds=np.float64(self.seconds))


#: videos up to this size are hashed whole for the cache key; larger ones by size, mtime and 64 sampled MiB blocks
FULL_HASH_BYTES = 256 << 20
_CONTENT: dict = {}


def video_fingerprint(path: Path) -> str:
    """A hash of the video's content (see :data:`FULL_HASH_BYTES`), memoized per (inode, size, mtime)."""
    st = path.stat()
    memo = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    if memo not in _CONTENT:
        h = hashlib.sha256(f"{st.st_size}|".encode())
        with open(path, "rb") as f:
            if st.st_size <= FULL_HASH_BYTES:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            else:  # sampled: the head, the tail and 62 blocks between; the mtime stands for the rest
                h.update(f"{st.st_mtime_ns}|".encode())
                for k in range(64):
                    f.seek((st.st_size - (1 << 20)) * k // 63)
                    h.update(f.read(1 << 20))
        _CONTENT.clear()
        _CONTENT[memo] = h.hexdigest()
    return _CONTENT[memo]


def cache_key(video: Path, people: Sequence[PersonBoxes], start: int, stop: int) -> str:
    h = hashlib.sha1()
    h.update(f"{video_fingerprint(video)}|{DETECTOR_VERSION}|{start}|{stop}".encode())
    for p in people:
        h.update(f"|{p.person_id}|".encode())
        if p.boxes is not None:
            h.update(np.ascontiguousarray(np.round(np.asarray(p.boxes, np.float64), 2)).tobytes())
        else:
            h.update(b"own-detection")
    return h.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    # The mode bits too, not only os.access: root may write anywhere, but a folder marked
    # read-only (shared data sets) is meant to stay untouched.
    try:
        return os.access(folder, os.W_OK) and bool(folder.stat().st_mode & 0o222)
    except OSError:
        return False


def cache_dirs(video: Path) -> list[Path]:
    """Candidate cache folders, best first: beside the video (if its folder is writable), then the user cache."""
    user = (
        Path(os.environ[CACHE_ENV])
        if os.environ.get(CACHE_ENV)
        else Path.home() / ".cache" / "htd_refine" / "keypoints"
    )
    here = video.resolve().parent
    return ([here / ".htd_refine_cache"] if _writable(here) else []) + [user]


def _find_cached(video: Path, key: str) -> Optional[Path]:
    for d in cache_dirs(video):
        p = d / f"{video.name}.{key}.npz"
        if os.path.lexists(p):
            return p
    return None


def _write_cache(video: Path, key: str, res: VideoLandmarks) -> Optional[Path]:
    from ..io.atomic import save_npz

    for d in cache_dirs(video):
        try:
            return save_npz(d / f"{video.name}.{key}.npz", **res.arrays())
        except OSError:
            continue
    return None


def _load_cached(path: Path, people: Sequence[PersonBoxes], start: int, stop: int, reader=None) -> tuple:
    """(the entry, None) when ``path`` is a sound entry for these people and frames, else (None, why).

    Checked before it is read: a regular file (never a FIFO or a device), no larger than its arrays need;
    then every field, as any input is."""
    import stat

    from ..io.validate import MAX_PIXELS

    P, T = len(people), stop - start
    try:
        st = os.stat(path)
    except OSError as e:
        return None, e.strerror
    if not stat.S_ISREG(st.st_mode):
        return None, "not a regular file"
    if st.st_size > 2 * P * T * (NUM_LANDMARKS * 4 * 4 + 3 * 4 + 8 + 1) + (1 << 20):
        return None, f"{st.st_size} bytes, more than {P} person(s) x {T} frames need"
    try:
        with np.load(path, allow_pickle=False) as z:
            res = VideoLandmarks(
                landmarks=z["landmarks"],
                detected=z["detected"],
                boxes=z["boxes"],
                person_ids=z["person_ids"],
                frames=z["frames"],
                fps=float(z["fps"]),
                image_size=tuple(int(v) for v in z["image_size"]),
                video=str(z["video"]),
                detector=str(z["detector"]),
                box_sources=[str(s) for s in z["box_sources"]],
                seconds=float(z["seconds"]),
                cached=True,
            )
    except Exception as e:  # not an npz, a missing field, objects, text where numbers belong
        return None, f"unreadable ({e.__class__.__name__})"
    L, det, bx = res.landmarks, res.detected, res.boxes
    checks = (
        ("detector", res.detector == DETECTOR_VERSION),
        ("landmarks", L.dtype.kind == "f" and L.shape == (P, T, NUM_LANDMARKS, 4)),
        ("detected", det.dtype == bool and det.shape == (P, T)),
        ("boxes", bx.dtype.kind == "f" and bx.shape == (P, T, 3)),
        ("person_ids", np.array_equal(res.person_ids, [p.person_id for p in people])),
        ("frames", np.array_equal(res.frames, np.arange(start, stop))),
        ("fps", np.isfinite(res.fps) and res.fps > 0),
        ("image_size", len(res.image_size) == 2 and (reader is None or tuple(res.image_size) == tuple(reader.size))),
    )
    bad = next((name for name, ok in checks if not ok), None)
    if bad is None:
        with np.errstate(invalid="ignore"):
            if not (np.isfinite(L).all() and (np.abs(L[..., :2]) < MAX_PIXELS).all()):
                bad = "landmarks"
            elif ((L[..., 2:] < -1e-3) | (L[..., 2:] > 1 + 1e-3)).any():
                bad = "landmarks"  # visibility and presence are probabilities
    if bad is not None:
        return None, f"field {bad!r} does not fit {P} person(s) x frames {start}..{stop - 1} of this detector"
    return res, None


def _checked_stop(video: Path, reader, start: int, stop: Optional[int]) -> int:
    """``stop`` (None: the video's end), refused if past the video's end or if [start, stop) is empty."""
    n = reader.num_frames
    stop = n if stop is None else int(stop)
    if stop > n:
        raise InputError(
            f"{video}: the video has {n} frames, frames up to {stop - 1} are needed "
            "(is it the video this motion came from?)"
        )
    if not 0 <= start < stop:
        raise InputError(f"{video}: empty frame range [{start}, {stop})")
    return stop


def _check_boxes(video: Path, people, T: int, start: int, stop: int) -> None:
    """Each person's boxes, if given, have one (cx, cy, side) row per frame of [start, stop)."""
    for p in people:
        if p.boxes is not None and np.asarray(p.boxes).shape != (T, 3):
            raise InputError(
                f"{video}: person {p.person_id}: boxes have shape {np.asarray(p.boxes).shape}, "
                f"expected ({T},3) for frames [{start}, {stop})"
            )


def _run_detectors(video: Path, reader, people, dets, start: int, stop: int, T: int, progress: bool):
    """Landmarks (P,T,33,4), detected (P,T), boxes (P,T,3) px of every person on every frame, and the start time."""
    P = len(people)
    L = np.zeros((P, T, NUM_LANDMARKS, 4), np.float32)
    found = np.zeros((P, T), bool)
    boxes = np.full((P, T, 3), np.nan, np.float32)
    for i, p in enumerate(people):
        if p.boxes is not None:
            boxes[i] = np.asarray(p.boxes, np.float32)
    bar = Progress(progress, T, f"keypoints {video.name}", every_s=5.0, unit="frame")
    t0 = time.perf_counter()
    try:
        for t, img in enumerate(reader.frames(start, stop)):
            for i, p in enumerate(people):
                b = None if p.boxes is None else boxes[i, t]
                if b is not None and not np.isfinite(b).all():
                    continue  # this person has no box here: not present, nothing detected
                out = dets[i](img, b)
                if out is not None:
                    L[i, t], found[i, t] = out, True
            bar.advance(1)
    finally:
        bar.close()
        for d in dets:
            d.close()
    return L, found, boxes, t0


def extract_landmarks(
    video,
    people: Optional[Sequence[PersonBoxes]] = None,
    start: int = 0,
    stop: Optional[int] = None,
    progress: bool = True,
    cache: bool = True,
    detector_factory: Optional[Callable] = None,
    log: Callable[[str], None] = lambda s: None,
) -> VideoLandmarks:
    """BlazePose landmarks for ``people`` (None: one person, BlazePose's own detection) in frames [start, stop).

    Each person's ``boxes`` must have ``stop - start`` rows. Raises :class:`InputError` for an
    unreadable or truncated video, or boxes that do not fit the frame range.
    """
    from ..io.video import open_video

    video = Path(video)
    reader = open_video(video)
    stop = _checked_stop(video, reader, start, stop)
    T = stop - start
    people = list(people) if people else [PersonBoxes(0, None, "BlazePose person detection")]
    _check_boxes(video, people, T, start, stop)
    key = cache_key(video, people, start, stop) if cache else None  # hashing the content: only when caching
    if cache:
        hit = _find_cached(video, key)
        if hit is not None:
            res, why = _load_cached(hit, people, start, stop, reader)
            if res is not None:
                log(f"keypoints from cache {hit}")
                return res
            log(f"cache entry {hit}: {why}; recomputing")  # and replaced below
    factory = detector_factory or (lambda tracking: BlazePose(tracking=tracking))
    dets = [factory(p.boxes is None) for p in people]
    L, found, boxes, t0 = _run_detectors(video, reader, people, dets, start, stop, T, progress)
    res = VideoLandmarks(
        landmarks=L,
        detected=found,
        boxes=boxes,
        person_ids=np.array([p.person_id for p in people], np.int64),
        frames=np.arange(start, stop, dtype=np.int64),
        fps=reader.fps,
        image_size=tuple(reader.size),
        video=str(video),
        box_sources=[p.source for p in people],
        seconds=time.perf_counter() - t0,
    )
    if cache:
        where = _write_cache(video, key, res)
        if where is not None:
            log(f"cached keypoints in {where}")
    return res
