"""Detect and repair mocap glitches (non-human joint speeds).

A transition between frames t and t+1 is *bad* when any joint moves faster
than ``max_speed`` (m/s; default 12, above sprinting hands/feet).  A run of
consecutive bad transitions a..b encloses the glitch frames a+1..b (a
one-frame spike gives two bad transitions).  Glitches of at most
``max_spike_frames`` frames with good frames on both sides are replaced by
linear interpolation between those neighbours.  A lone fast step (one bad
transition with no return) is kept (a real fast swing) unless it exceeds
``teleport_factor * max_speed``, then the clip is split there.  Longer
glitches and glitches touching a clip end are cut out, splitting
the clip into segments; segments shorter than ``min_segment_frames`` are
discarded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .clip import MocapClip

__all__ = ["GlitchReport", "joint_speeds", "find_glitches", "clean_glitches"]


@dataclass
class GlitchReport:
    """What :func:`clean_glitches` did to one clip (frame indices of the input)."""

    name: str
    interpolated: list[tuple[int, int]] = field(default_factory=list)  # [start, stop)
    removed: list[tuple[int, int]] = field(default_factory=list)       # [start, stop)
    cuts: list[int] = field(default_factory=list)  # splits between frame c-1 and c
    fast_steps: list[int] = field(default_factory=list)  # lone fast steps kept
    segments: list[tuple[int, int]] = field(default_factory=list)      # kept [start, stop)
    dropped_segments: list[tuple[int, int]] = field(default_factory=list)
    max_speed_before: float = 0.0

    @property
    def changed(self) -> bool:
        return bool(self.interpolated or self.removed or self.cuts or self.dropped_segments)


def joint_speeds(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(T-1, J) joint speeds in m/s between consecutive frames."""
    dt = np.diff(times)[:, None]
    return np.linalg.norm(np.diff(positions, axis=0), axis=-1) / dt


def find_glitches(clip: MocapClip, max_speed: float = 12.0) -> list[tuple[int, int]]:
    """Runs ``(a, b)`` of consecutive bad transitions (inclusive indices)."""
    if clip.num_frames < 2:
        return []
    bad = np.any(joint_speeds(clip.positions, clip.frame_times()) > max_speed, axis=1)
    runs, k = [], 0
    while k < len(bad):
        if bad[k]:
            s = k
            while k + 1 < len(bad) and bad[k + 1]:
                k += 1
            runs.append((s, k))
        k += 1
    return runs


def clean_glitches(clip: MocapClip, max_speed: float = 12.0, max_spike_frames: int = 4,
                   min_segment_frames: int = 10, teleport_factor: float = 2.0,
                   ) -> tuple[list[MocapClip], GlitchReport]:
    """Repair short spikes and split at long glitches; see module docstring.

    Returns (clean clips, report).  Interpolated clips lose
    ``local_rotations`` (they no longer match the positions).
    """
    t_all = clip.num_frames
    rep = GlitchReport(name=clip.name)
    if t_all >= 2:
        rep.max_speed_before = float(joint_speeds(clip.positions, clip.frame_times()).max())
    runs = _merge_close(find_glitches(clip, max_speed), max_spike_frames)
    if not runs:
        rep.segments = [(0, t_all)]
        return [clip], rep
    pos = clip.positions.copy()
    times = clip.frame_times()
    step_speed = joint_speeds(pos, times).max(axis=1)
    keep = np.ones(t_all, dtype=bool)
    for a, b in runs:
        first, last = a + 1, b  # glitch frames [first, last]
        at_start, at_end = a == 0, b == t_all - 2
        n = last - first + 1
        if n >= 1 and not at_start and not at_end and n <= max_spike_frames:
            lo, hi = first - 1, last + 1
            w = ((times[first:last + 1] - times[lo]) / (times[hi] - times[lo]))[:, None, None]
            pos[first:last + 1] = (1 - w) * pos[lo] + w * pos[hi]
            rep.interpolated.append((first, last + 1))
        elif n <= 0 and not at_start and not at_end:
            # one fast step with no return: a real fast swing unless far
            # beyond the limit (a teleport), then split there
            if step_speed[a] >= teleport_factor * max_speed:
                rep.cuts.append(a + 1)
            else:
                rep.fast_steps.append(a)
        else:
            # glitch too long, or touching a clip end (where the bad frame
            # cannot be told from its neighbour): drop conservatively
            s_ = 0 if at_start else first
            e_ = t_all - 1 if at_end else last
            keep[s_:e_ + 1] = False
            rep.removed.append((s_, e_ + 1))
    return _split(clip, pos, keep, rep, min_segment_frames), rep


def _merge_close(runs: list[tuple[int, int]], gap: int) -> list[tuple[int, int]]:
    """Join runs separated by <= ``gap`` good transitions: a displaced block
    of frames shows as a bad step in, good steps inside, and a bad step out."""
    out: list[tuple[int, int]] = []
    for a, b in runs:
        if out and a - out[-1][1] <= gap:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def _split(clip: MocapClip, pos: np.ndarray, keep: np.ndarray, rep: GlitchReport,
           min_len: int) -> list[MocapClip]:
    breaks = np.zeros(len(keep), dtype=bool)
    breaks[rep.cuts] = True
    segs, s = [], None
    for k in range(len(keep)):
        if s is not None and (not keep[k] or breaks[k]):
            segs.append((s, k))
            s = None
        if keep[k] and s is None:
            s = k
    if s is not None:
        segs.append((s, len(keep)))
    fixed = clip.replace(positions=pos,
                         local_rotations=None if rep.interpolated else clip.local_rotations)
    out = []
    for i, (a, b) in enumerate(segs):
        if b - a < min_len:
            rep.dropped_segments.append((a, b))
            continue
        rep.segments.append((a, b))
        name = clip.name if len(segs) == 1 else f"{clip.name}_seg{i}"
        sub = fixed.subclip(a, b, name=name)
        sub.meta["glitch_segment"] = (a, b)
        out.append(sub)
    return out
