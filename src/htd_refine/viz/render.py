"""Compose the panels into one H.264 MP4: [in-camera overlay | world view] over a speed/acceleration strip.

Decoding, drawing and encoding overlap: PyAV decodes and libx264 encodes in their own
threads (both release the GIL), so the frame rate is bounded by the slowest of the three,
usually the Pillow drawing (see ``benchmarks/render_speed.py``).
"""
from __future__ import annotations

import dataclasses
import itertools
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from PIL import Image, ImageDraw

from ..conventions import SMPL_JOINT_NAMES
from ..core.errors import InputError
from ..core.progress import Progress
from ..io.video import VideoReader, VideoWriter
from .overlay import OverlayPanel
from .scene import Motion, frame_lookup, ground_height, timeline
from .trace import TracePanel
from .world import WorldPanel


@dataclass
class RenderOptions:
    """joint: SMPL joint whose speed/acceleration is traced under the frames (None: no strip).
    scale: output scale relative to the input resolution. crf/preset: x264 quality and speed.
    keypoints: draw the 2D keypoints. progress: tqdm on a tty, else a line every few seconds.
    world_distance_m, world_elevation_deg, world_azimuth_deg: the follow camera."""

    joint: Optional[str] = "left_ankle"
    scale: float = 1.0
    crf: int = 20
    preset: str = "veryfast"
    keypoints: bool = True
    progress: bool = True
    world_distance_m: float = 5.0
    world_elevation_deg: float = 20.0
    world_azimuth_deg: float = 40.0
    body: str = "mesh"  # world view: "mesh" (the skinned body) or "capsules"
    #: at most this many frames drawn (0: every frame); a longer timeline is decimated to every k-th frame
    #: and written at fps/k, so it plays in real time (:func:`render_stride`)
    max_frames: int = 0


@dataclass
class RenderStats:
    frames: int
    size: tuple[int, int]
    fps: float
    wall_s: float
    draw_s: dict = field(default_factory=dict)  # CPU seconds of the drawing thread per stage
    encode_s: float = 0.0  # CPU seconds of the thread that feeds x264 (RGB->YUV + x264's own share)
    decode_wait_s: float = 0.0
    cpu_s: float = 0.0  # process CPU time, all threads (decoder, drawing, encoder)

    @property
    def frames_per_s(self) -> float:
        return self.frames / max(self.wall_s, 1e-9)

    def summary(self) -> str:
        per = {k: 1e3 * v / max(self.frames, 1) for k, v in self.draw_s.items()}
        parts = ", ".join(f"{k} {v:.1f}" for k, v in per.items() if k != "setup")
        return (
            f"{self.frames} frames {self.size[0]}x{self.size[1]} in {self.wall_s:.1f} s = "
            f"{self.frames_per_s:.1f} frames/s, "
            f"CPU {1e3 * self.cpu_s / max(self.frames, 1):.0f} ms/frame in all threads "
            f"(drawing thread CPU ms/frame: {parts}; "
            f"encoder feed thread {1e3 * self.encode_s / max(self.frames, 1):.1f}; "
            f"wall ms/frame waiting for the decoder {1e3 * self.decode_wait_s / max(self.frames, 1):.1f})"
        )


def _meshes(motions):
    from .mesh_draw import PosedMeshes

    return PosedMeshes(motions)


def _even(n: float) -> int:
    n = int(round(n))
    return n + (n & 1)


def scale_motion(m: Motion, s: float) -> Motion:
    """The same motion seen by a camera whose image is scaled by ``s`` (intrinsics and keypoints scale)."""
    if s == 1.0:
        return m
    K = m.K.copy()
    K[:, :2] *= s
    w, h = m.image_size
    return dataclasses.replace(
        m, K=K, image_size=(int(round(w * s)), int(round(h * s))), kp2d=None if m.kp2d is None else m.kp2d * s
    )


def check_video(video: VideoReader, motions: Sequence[Motion], start: int, stop: int, explicit_mapping: bool) -> None:
    """The video must cover the motion's frames and have its image size (errors name the video)."""
    need = stop
    if video.num_frames < need or (not explicit_mapping and video.num_frames != stop - start):
        raise InputError(
            f"{video.path}: video has {video.num_frames} frames, the motion has {stop - start} "
            f"(frames {start}..{stop - 1}); pass the video the motion was made from, or --video-start"
        )
    fps = motions[-1].fps
    if abs(video.fps - fps) > 0.01 * fps:  # frames are matched one to one; only the timing labels differ
        print(
            f"note: {video.path} runs at {video.fps:g} fps, the motion says {fps:g} fps; the MP4 uses the video's rate",
            file=sys.stderr,
        )
    size = motions[0].image_size
    if tuple(video.size) != tuple(size):
        raise InputError(
            f"{video.path}: video is {video.size[0]}x{video.size[1]} px (after rotation {video.rotation}°), "
            f"the motion's camera is for {size[0]}x{size[1]}"
        )


def _prefetch(it, depth: int = 6):
    """Run a frame iterator in a thread (PyAV decodes without the GIL); re-raise its errors here."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def work():
        try:
            for x in it:
                while not stop.is_set():
                    try:
                        q.put(x, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as e:  # handed to the consumer
            q.put(e)

    th = threading.Thread(target=work, daemon=True)
    th.start()
    try:
        while True:
            x = q.get()
            if x is done:
                return
            if isinstance(x, BaseException):
                raise x
            yield x
    finally:
        stop.set()


class Layout:
    """Where the panels go in the output frame."""

    def __init__(self, size: tuple[int, int], trace: bool):
        w, h = size
        self.overlay = (w, h)
        self.world = (_even(max(h * 0.8, w * 0.75)) + (w & 1), h)  # even total width: no padding in yuv420p
        width = w + self.world[0]
        self.trace = (width, _even(max(h * 0.2, 90))) if trace else (width, 0)
        self.bar = max(_even(h / 160), 4) + ((h + self.trace[1]) & 1)
        self.size = (width, h + self.trace[1] + self.bar)


#: the largest output frame rendered (pixels; the frames are held as RGB images in a short queue): 64 Mpx ≈ 190 MB
MAX_RENDER_PIXELS = 64_000_000


def check_output_size(image_size, scale: float, trace: bool, where) -> tuple[int, int]:
    """The output frame size for a motion of ``image_size`` at ``scale``; an ``InputError`` naming ``where`` and
    the field when it is not a sane size, before anything is allocated."""
    try:
        w, h = (float(v) for v in image_size)
    except (TypeError, ValueError):
        raise InputError(f"{where}: field 'image_size' is {image_size!r}, expected (width, height) px") from None
    if not (1 <= w * scale < 1e6 and 1 <= h * scale < 1e6):
        raise InputError(f"{where}: field 'image_size' {w:g}x{h:g} px at --scale {scale:g} is not a drawable size")
    size = Layout((_even(w * scale), _even(h * scale)), trace).size
    if size[0] * size[1] > MAX_RENDER_PIXELS:
        fit = max(0.01, scale * (MAX_RENDER_PIXELS / (size[0] * size[1])) ** 0.5 * 0.95)
        raise InputError(
            f"{where}: field 'image_size' {int(w)}x{int(h)} px makes {size[0]}x{size[1]} px output frames "
            f"(at most {MAX_RENDER_PIXELS / 1e6:g} Mpx); pass --scale {fit:.2f} or less"
        )
    return size


def _panels(motions, lookups, size, lay, options: RenderOptions):
    """The overlay, world and (with ``options.joint``) trace panels of a render."""
    overlay = OverlayPanel(motions, lookups, size, show_keypoints=options.keypoints)
    world = WorldPanel(
        motions,
        lookups,
        lay.world,
        ground_height(motions),
        distance=options.world_distance_m,
        elevation_deg=options.world_elevation_deg,
        azimuth_deg=options.world_azimuth_deg,
        meshes=_meshes(motions) if options.body == "mesh" else None,
    )
    trace = None
    if options.joint is not None:
        if options.joint not in SMPL_JOINT_NAMES:
            raise ValueError(f"unknown joint {options.joint!r}; expected one of {', '.join(SMPL_JOINT_NAMES)}")
        trace = TracePanel(motions, lookups, lay.trace, SMPL_JOINT_NAMES.index(options.joint), options.joint)
    return overlay, world, trace


def _draw_frame(canvas, frame, f: int, F: int, panels, lay, timers: dict):
    """Frame ``f`` of ``F`` composed on ``canvas`` (video, overlay, world view, trace, progress strip); a copy.

    ``timers`` (seconds of this thread's CPU per panel) are accumulated.
    """
    overlay, world, trace = panels
    ta = time.thread_time()
    # The overlay draws straight onto the canvas; whatever spills past its panel is
    # covered by the world view and the strip pasted after it.
    canvas.paste(Image.fromarray(frame), (0, 0))
    overlay.draw(canvas, f)
    tb = time.thread_time()
    wimg = world.render(f)
    tc = time.thread_time()
    canvas.paste(wimg, (lay.overlay[0], 0))
    y = lay.overlay[1]
    td = time.thread_time()
    if trace is not None:
        canvas.paste(trace.render(f), (0, y))
        y += lay.trace[1]
    te = time.thread_time()
    d = ImageDraw.Draw(canvas)
    d.rectangle((0, y, lay.size[0], lay.size[1]), fill=(30, 32, 38))
    d.rectangle((0, y, int(round(lay.size[0] * (f + 1) / F)), lay.size[1]), fill=(40, 160, 255))
    arr = canvas.copy()  # a memcpy; the encoder thread converts it to YUV
    tf = time.thread_time()
    timers["overlay"] += tb - ta
    timers["world"] += tc - tb
    timers["trace"] += te - td
    timers["compose"] += (td - tc) + (tf - te)
    return arr


def render_stride(frames: int, max_frames: int) -> int:
    """k: draw every k-th of ``frames`` so that at most ``max_frames`` are drawn (0: no limit, k = 1)."""
    return 1 if max_frames <= 0 or frames <= max_frames else -(-frames // int(max_frames))


def _encode_frames(out_path, fps, size, options: RenderOptions, src, F, prog, where: str, start: int, draw):
    """Draw the timeline frames ``F`` (a range; ``draw(f, video_frame)``) and encode them on a second thread;
    (encode CPU s, decode wait s). ``src`` yields one video frame per drawn frame.

    The encoder thread overlaps the H.264 encode with the next frame's drawing; an error in it stops the loop.
    """
    enc, wait = {"s": 0.0}, 0.0
    with VideoWriter(out_path, fps=fps, size=size, crf=options.crf, preset=options.preset) as writer:
        jobs: queue.Queue = queue.Queue(maxsize=4)
        failure: list = []

        def encode():
            while True:
                item = jobs.get()
                if item is None:
                    return
                if failure:
                    continue
                try:
                    te = time.thread_time()
                    writer.write(item)
                    enc["s"] += time.thread_time() - te
                except BaseException as e:
                    failure.append(e)

        th = threading.Thread(target=encode, daemon=True)
        th.start()
        try:
            for f in F:
                tw = time.perf_counter()
                frame = next(src, None)
                wait += time.perf_counter() - tw
                if frame is None:
                    raise InputError(f"{where}: ended early at frame {start + f}")
                arr = draw(f, frame)
                if failure:
                    raise failure[0]
                jobs.put(arr)
                prog.advance()
        finally:
            jobs.put(None)
            th.join()
            prog.close()
        if failure:
            raise failure[0]
    return enc["s"], wait


def render_video(
    out_path,
    motions: Sequence[Motion],
    video: Optional[VideoReader] = None,
    video_start: int = 0,
    options: RenderOptions = RenderOptions(),
    explicit_mapping: bool = False,
) -> RenderStats:
    """Render ``motions`` (drawn in order; the refinement last) into ``out_path`` (H.264 MP4, atomic).

    video: the input video (frames drawn under the overlay), or None for a neutral background.
    video_start: added to every motion's frame indices (the video frame of motion frame 0).
    explicit_mapping: the motions carry real video frame indices, so the video may be longer.
    """
    if not motions:
        raise ValueError("nothing to render")
    if video_start:
        motions = [dataclasses.replace(m, frames=m.frames + int(video_start)) for m in motions]
        explicit_mapping = True
    # Motions that carry their own video frame indices (tracks, several people) may cover part of the video.
    explicit_mapping = explicit_mapping or any(not np.array_equal(m.frames, np.arange(m.num_frames)) for m in motions)
    start, stop = timeline(motions)
    if video is not None:
        check_video(video, motions, start, stop, explicit_mapping)
        if not explicit_mapping:
            start, stop = 0, video.num_frames
    s = float(options.scale)
    motions = [scale_motion(m, s) for m in motions]
    size = (_even(motions[0].image_size[0]), _even(motions[0].image_size[1]))
    size = motions[0].image_size if s == 1.0 else size
    lookups = [frame_lookup(m, start, stop) for m in motions]
    F = stop - start
    lay = Layout(size, options.joint is not None)
    fps = video.fps if video is not None else motions[0].fps

    k = render_stride(F, options.max_frames)
    drawn = range(0, F, k)
    if k > 1:
        fps = fps / k
        print(f"note: {F:,} frames are more than {options.max_frames:,}: drawing 1 frame in {k} "
              f"({len(drawn):,} frames at {fps:g} fps, real time kept); --max-frames 0 draws every frame, "
              "--range A:B renders a page at the full rate", file=sys.stderr)
    t0 = time.perf_counter()
    overlay, world, trace = _panels(motions, lookups, size, lay, options)
    setup_s = time.perf_counter() - t0

    if video is not None:
        src = _prefetch(video.frames(start, stop, size=size))
        if k > 1:  # every frame is decoded (the decoder cannot seek cheaply), every k-th drawn
            src = itertools.islice(src, 0, None, k)
    else:
        bg = overlay.background()
        src = (bg for _ in drawn)
    canvas = Image.new("RGB", lay.size, (0, 0, 0))
    timers = {"setup": setup_s, "overlay": 0.0, "world": 0.0, "trace": 0.0, "compose": 0.0}
    enc = {"s": 0.0}
    prog = Progress(options.progress, len(drawn), "render", every_s=5.0, unit="frame")
    t_start = time.perf_counter()
    c_start = time.process_time()
    where = f"{getattr(video, 'path', 'video')}"
    panels = (overlay, world, trace)
    enc["s"], wait = _encode_frames(out_path, fps, lay.size, options, src, drawn, prog, where, start,
                                    lambda f, frame: _draw_frame(canvas, frame, f, F, panels, lay, timers))
    wall = time.perf_counter() - t_start
    return RenderStats(
        frames=len(drawn),
        size=lay.size,
        fps=fps,
        wall_s=wall,
        draw_s=timers,
        encode_s=enc["s"],
        decode_wait_s=wait,
        cpu_s=time.process_time() - c_start,
    )
