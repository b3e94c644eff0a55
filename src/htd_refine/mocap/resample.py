"""Resample clips to a fixed frame rate by interpolating global positions."""

from __future__ import annotations

import numpy as np

from .clip import MocapClip

__all__ = ["resample_clip"]


def resample_clip(clip: MocapClip, fps: float = 30.0) -> MocapClip:
    """Linearly interpolate ``clip.positions`` onto a uniform ``fps`` grid.

    Uses ``clip.times`` when present (uneven per-frame dt), else
    ``arange(T) / clip.fps``.  The new grid starts at the first timestamp
    and never extrapolates past the last.  Rotations cannot be linearly
    interpolated, so ``local_rotations`` is dropped unless no resampling is
    needed.  Returns a new clip with ``times=None``.
    """
    if fps <= 0:
        raise ValueError(f"{clip.source}: target fps must be positive, got {fps}")
    t_src = clip.frame_times()
    if clip.times is None and abs(clip.fps - fps) < 1e-9:
        return clip.replace(meta=dict(clip.meta))
    if clip.num_frames < 2:
        return clip.replace(fps=float(fps), times=None, local_rotations=None,
                            meta={**clip.meta, "resampled_from_fps": clip.fps})
    if np.any(np.diff(t_src) <= 0):
        raise ValueError(f"{clip.source}: timestamps must increase strictly")
    n = int(np.floor((t_src[-1] - t_src[0]) * fps + 1e-6)) + 1
    t_new = t_src[0] + np.arange(n) / fps
    flat = clip.positions.reshape(clip.num_frames, -1)
    # linear interpolation per coordinate: index arithmetic, vectorised
    idx = np.clip(np.searchsorted(t_src, t_new, side="right") - 1, 0, len(t_src) - 2)
    w = ((t_new - t_src[idx]) / (t_src[idx + 1] - t_src[idx]))[:, None]
    out = (1.0 - w) * flat[idx] + w * flat[idx + 1]
    return clip.replace(
        positions=out.reshape(n, clip.num_joints, 3), fps=float(fps), times=None,
        local_rotations=None, meta={**clip.meta, "resampled_from_fps": clip.fps},
    )
