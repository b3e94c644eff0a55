"""Video decoding and encoding through PyAV (FFmpeg's libraries, from the registry wheel).

Reading (:func:`open_video`) honours the rotation that phones store as metadata (a display
matrix in the stream/frame side data, or an old-style ``rotate`` tag): frames come out
upright and ``size`` is the upright (width, height). Writing (:class:`VideoWriter`) makes an
H.264 MP4 (libx264, yuv420p) into a temporary file beside the target and renames it on
success, so a failure never leaves a half-written video.

Images are HxWx3 ``uint8`` RGB throughout; frame indices count from 0.
"""
from __future__ import annotations

import contextlib
from fractions import Fraction
from pathlib import Path
from typing import Iterator, Optional, Union

import numpy as np

from ..core.errors import InputError, OutputError
from .atomic import atomic_path

__all__ = ["VideoReader", "VideoWriter", "open_video", "upright"]


def _av():
    import av  # imported lazily: `htd-refine --help` must not pay for FFmpeg

    return av


def upright(image: np.ndarray, rotation: int) -> np.ndarray:
    """Turn a decoded frame upright: ``rotation`` is the counter-clockwise display rotation in degrees (a multiple of
    90)."""
    k = (int(round(rotation / 90.0))) % 4
    return np.ascontiguousarray(np.rot90(image, k=k)) if k else image


def _rotation_of(stream, first_frame) -> int:
    """Counter-clockwise display rotation (degrees, multiple of 90) from the frame's display matrix or the stream's
    'rotate' tag."""
    rot = None
    if first_frame is not None:
        try:
            r = first_frame.rotation  # from the DISPLAYMATRIX side data (FFmpeg copies the stream's onto frames)
            if r is not None:
                rot = float(r)
        except Exception:
            rot = None
    if not rot and "rotate" in (stream.metadata or {}):
        try:
            rot = -float(stream.metadata["rotate"])  # old tag: clockwise degrees
        except ValueError:
            rot = None
    rot = rot or 0.0
    return int(round(rot / 90.0)) * 90 % 360


class VideoReader:
    """An opened video. Attributes:

    path: the file; fps: frames per second (the container's average rate);
    num_frames: number of frames; size: (width, height) in pixels *after* rotation;
    rotation: counter-clockwise display rotation in degrees from the metadata (0, 90, 180, 270);
    codec: decoder name.
    """

    def __init__(self, path: Union[str, Path]):
        av = _av()
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a folder, not a video")
        if not self.path.is_file():  # a FIFO or a device would block or never end
            raise InputError(f"{self.path}: not a regular file (a pipe or a device); give a video file")
        try:
            with av.open(str(self.path)) as c:
                if not c.streams.video:
                    raise InputError(f"{self.path}: no video stream")
                s = c.streams.video[0]
                rate = s.average_rate or s.guessed_rate or s.base_rate
                if not rate or float(rate) <= 0:
                    raise InputError(f"{self.path}: no frame rate in the video stream")
                self.fps = float(rate)
                self._rate = Fraction(rate)
                self.codec = s.codec_context.name
                n = int(s.frames or 0)
                first = None
                for first in c.decode(s):
                    break
                if first is None:
                    raise InputError(f"{self.path}: no decodable video frame")
                self.rotation = _rotation_of(s, first)
                w, h = first.width, first.height
                if n <= 0:  # containers without a frame count (mkv, webm, some streams): count packets
                    c.seek(0)
                    n = sum(1 for p in c.demux(s) if p.size)
        except InputError:
            raise
        except Exception as e:  # av.error.* : not a video, truncated header, unknown codec
            raise InputError(f"{self.path}: not a readable video ({e.__class__.__name__}: {e})") from None
        self.num_frames = n
        self.size = (h, w) if self.rotation in (90, 270) else (w, h)

    def __repr__(self) -> str:
        return (
            f"VideoReader({str(self.path)!r}, fps={self.fps:g}, num_frames={self.num_frames}, "
            f"size={self.size}, rotation={self.rotation})"
        )

    def frames(
        self, start: int = 0, stop: Optional[int] = None, size: Optional[tuple[int, int]] = None
    ) -> Iterator[np.ndarray]:
        """Yield upright HxWx3 uint8 RGB frames ``start <= i < stop`` (``stop=None``: to the end).

        size: optional upright (width, height) to scale to (FFmpeg's swscale, bilinear).

        Decodes from the beginning (exact frame indices; seeking by timestamp is not frame
        exact on every file). A video that ends early or breaks while decoding is an
        :class:`InputError` naming the file and the frame.
        """
        av = _av()
        stop = self.num_frames if stop is None else min(int(stop), self.num_frames)
        start = max(int(start), 0)
        i = 0
        try:
            with av.open(str(self.path)) as c:
                s = c.streams.video[0]
                s.thread_type = "AUTO"  # frame threads: decoding 720p H.264 is then far faster than drawing
                kw = {}
                if size is not None and tuple(size) != tuple(self.size):
                    w, h = int(size[0]), int(size[1])
                    kw = dict(width=h, height=w) if self.rotation in (90, 270) else dict(width=w, height=h)
                    kw["interpolation"] = "BILINEAR"
                for frame in c.decode(s):
                    if i >= stop:
                        break
                    if i >= start:
                        yield upright(frame.to_ndarray(format="rgb24", **kw), self.rotation)
                    i += 1
        except InputError:
            raise
        except GeneratorExit:
            raise
        except Exception as e:
            raise InputError(f"{self.path}: video breaks at frame {i} ({e.__class__.__name__}: {e})") from None
        if i < stop:
            raise InputError(f"{self.path}: video is truncated: {i} frames decoded, {self.num_frames} expected")

    def read_all(self, start: int = 0, stop: Optional[int] = None) -> np.ndarray:
        """All frames ``[start, stop)`` as one (N, H, W, 3) uint8 array (small videos only)."""
        return np.stack(list(self.frames(start, stop)))


def open_video(path: Union[str, Path]) -> VideoReader:
    """Open a video for reading; raises :class:`InputError` naming the file when it cannot be read."""
    return VideoReader(path)


def _even(n: int) -> int:
    return n + (n & 1)


class VideoWriter:
    """Write an H.264 MP4 atomically::

        with VideoWriter("out.mp4", fps=30, size=(720, 1280)) as w:
            for img in images:        # HxWx3 uint8 RGB, H=size[1], W=size[0]
                w.write(img)

    ``size`` is (width, height); odd sizes are padded by one pixel on the right/bottom (yuv420p
    needs even sizes), so pixel coordinates are unchanged. The file appears only when the
    block ends without an exception; an unwritable path is an :class:`OutputError` (an InputError) naming it.

    crf: x264 constant rate factor (lower = better; 18 is visually lossless-ish, 23 default).
    preset: x264 speed preset ("veryfast" keeps encoding well ahead of real time at 720p).
    """

    def __init__(
        self,
        path: Union[str, Path],
        fps: float,
        size: tuple[int, int],
        crf: int = 20,
        preset: str = "veryfast",
        codec: Optional[str] = None,
    ):
        self.path = Path(path)
        self.fps = float(fps)
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ValueError(f"{self.path}: fps must be positive, got {fps}")
        w, h = int(size[0]), int(size[1])
        if w < 2 or h < 2:
            raise ValueError(f"{self.path}: video size must be at least 2x2, got {size}")
        self.size = (w, h)
        self.encoded_size = (_even(w), _even(h))
        self.crf, self.preset, self.codec = crf, preset, codec
        self.frames_written = 0
        self._container = self._stream = self._tmp = self._atomic = None

    # -- lifecycle ---------------------------------------------------------------------
    def __enter__(self) -> "VideoWriter":
        av = _av()
        if self.path.is_dir():
            raise OutputError(f"{self.path}: output is a folder")
        # io.atomic's temporary: our naming (stale ones are cleaned), the replaced file's mode
        # (or the umask's), errors naming the target.
        self._atomic = atomic_path(self.path, suffix=".mp4")
        self._tmp = self._atomic.__enter__()
        try:
            self._container = av.open(str(self._tmp), mode="w", format="mp4")
            codec = self.codec or ("libx264" if "libx264" in av.codecs_available else "h264")
            rate = Fraction(self.fps).limit_denominator(1001)
            s = self._container.add_stream(codec, rate=rate)
            s.width, s.height = self.encoded_size
            s.pix_fmt = "yuv420p"
            if codec == "libx264":
                s.options = {"crf": str(self.crf), "preset": self.preset}
            self._stream = s
        except Exception:
            self._abort()
            raise
        return self

    def write(self, image) -> None:
        """Append one HxWx3 uint8 RGB frame of the writer's size (a NumPy array or an RGB PIL image)."""
        av = _av()
        if getattr(image, "mode", None) == "RGB" and tuple(image.size) == self.size == self.encoded_size:
            self._encode(av.VideoFrame.from_image(image))  # PIL → frame without an intermediate array
            return
        img = np.asarray(image)
        w, h = self.size
        if img.shape != (h, w, 3):
            raise ValueError(f"{self.path}: frame {self.frames_written} has shape {img.shape}, expected {(h, w, 3)}")
        if img.dtype != np.uint8:
            img = np.clip(img, 0, 255).astype(np.uint8)
        W, H = self.encoded_size
        if (W, H) != (w, h):
            img = np.pad(img, ((0, H - h), (0, W - w), (0, 0)), mode="edge")
        self._encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24"))

    def _encode(self, frame) -> None:
        try:
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
        except OSError as e:  # a full disk: the message names the target, never the temporary
            raise OutputError(f"{self.path}: cannot write output ({e.strerror or e.__class__.__name__})") from None
        self.frames_written += 1

    def _abort(self) -> None:
        if self._container is not None:
            with contextlib.suppress(Exception):
                self._container.close()
        self._container = None
        if self._atomic is not None:  # removes the temporary, leaves the target as it was
            atomic, self._atomic = self._atomic, None
            with contextlib.suppress(BaseException):
                atomic.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._abort()
            return
        if self.frames_written == 0:
            self._abort()
            raise ValueError(f"{self.path}: no frames were written")
        try:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
            self._container = None
            atomic, self._atomic = self._atomic, None
            atomic.__exit__(None, None, None)  # chmod + rename onto the target
        except OSError as e:
            self._abort()
            raise OutputError(f"{self.path}: cannot write output ({e.strerror or e.__class__.__name__})") from None
        except Exception:
            self._abort()
            raise
