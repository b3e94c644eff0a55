"""The 2D shape estimate corrected by an independent measure of the init's depth (:mod:`.shape`).

From 2D keypoints alone a subject ×k the mean size and an init placed ×k too far look the same. Two measures of the
init's depth that do not come from the init itself tell them apart: planted-foot rays meeting a known floor
(:mod:`.shape_floor`) and, with a given camera that moves, stances of a planted foot triangulated from its positions
(:mod:`.shape_parallax`). Each divides the 2D bone factors by the depth error it measures (as much of it as its
rule applies) and refits the shape through the caller's ``refit(k)``; ``res`` (a
:class:`~.shape.ShapeEstimate`) gets ``depth_factor`` and the line that says what was done.
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np
import torch

#: why a camera recovered from the roots gives the shape estimate no floor evidence (the report's ``shape.floor``)
NO_FLOOR_FROM_ROOTS = "no floor evidence: the camera is recovered from the roots (it moves with the init's depth)"


def floor_corrected(seq, body, res, b: torch.Tensor, refit: Callable[[float], torch.Tensor], max_frames: int,
                    max_depth_error: float, weight: float = 1.0, ground_y: float = 0.0, deadband: float = 0.0,
                    rays: Optional[dict] = None, rule=None) -> torch.Tensor:
    """The shape refitted to the 2D factors divided by the init's depth error that planted-foot rays meeting
    the floor y = 0 give (:mod:`.shape_floor`); ``b`` itself without that evidence (a camera recovered from
    the roots, no planted foot) or when it exceeds ``max_depth_error``. ``weight`` < 1 takes the factor to that
    power: the geometric mean of the init's depth and the floor's for 0.5, two measures of one depth with
    errors of a size (docs/results.md). ``rule``: a :class:`~.shape_floor.FloorRule` (the share of the factor
    applied from the rays' count and spread; ``weight`` and ``deadband`` then unused). Sets ``res.depth_factor``,
    ``res.floor``."""
    from .camera import FROM_ROOTS, camera_source
    from .shape_floor import floor_depth

    T = seq.num_frames
    idx = np.unique(np.linspace(0, T - 1, min(T, max_frames)).round().astype(int))
    b0, rd = b, None
    few = {} if rule is None else {"min_frames": rule.min_rays, "min_share": 0.0}  # the rule weighs a few rays
    for _ in range(2):  # the ray's ankle height and leg swing are the posed body's: measure again with the refit
        rd = floor_depth(seq, body, idx, from_roots=camera_source(seq) == FROM_ROOTS, betas=b, ground_y=ground_y,
                         **(rays or {}), **few)
        if rd is None:
            res.floor = NO_FLOOR_FROM_ROOTS
            return b0
        if rd.reason:
            res.floor = f"no floor evidence: {rd.reason}"
            return b0
        k = rd.factor
        moved = "" if rd.transport == 1.0 else f", x{rd.transport:.3f} of it carried from the rays' frames to all"
        if not (np.isfinite(k) and abs(k - 1.0) <= max_depth_error):
            res.floor = (f"floor evidence not used: the rays of {rd.frames} planted feet put the init's depth "
                         f"x{k:.3f} off, more than an init's depth error (±{max_depth_error:.0%})")
            return b0
        ka = k**weight if rule is None else rule.applied(rd)
        if rule is not None and ka == 1.0:
            break
        b = refit(ka)
    if rule is not None and ka == 1.0:  # within the rays' own noise
        res.floor = (f"{rd.frames} planted-foot rays meet the floor: the init's depth x{k:.3f}{moved}, within the "
                     f"rays' own noise (±{rule.z * rule.sigma(rd):.1%}; the 2D estimate kept)")
        return b0
    if rule is None and abs(ka - 1.0) < deadband:  # an HMR's usual depth error: the floor's own error is as large
        res.floor = (f"{rd.frames} planted-foot rays meet the floor: the init's depth x{k:.3f}, within the "
                     f"±{deadband:.0%} dead band of the floor evidence (the 2D estimate kept)")
        return b0
    res.depth_factor = float(ka)
    res.floor = f"{rd.frames} planted-foot rays meet the floor: the init's depth x{k:.3f}{moved}" + (
        "" if rule is None else f", x{ka:.3f} applied (±{rule.sigma(rd):.1%})")
    return b


def _transported(pd, frame_size: np.ndarray):
    """``pd`` with its factor carried from the stances' frames (``pd.rows``) to every frame by the 2D size factor's
    variation (its median over all frames over its median at the stances': round 7's transport of the floor,
    :func:`.shape_floor._transport`), where at least 5 stance frames and 10 frames are measured."""
    from dataclasses import replace

    from .shape_floor import _transport

    fs, rows = np.asarray(frame_size, np.float64), np.asarray(pd.rows, int)
    if not (np.isfinite(fs[rows]).sum() >= 5 and np.isfinite(fs).sum() >= 10):
        return pd
    return replace(pd, factor=float(pd.factor * _transport(fs, rows)))


def parallax_corrected(seq, body, res, b: torch.Tensor, refit: Callable[[float], torch.Tensor], max_frames: int,
                       rule, frame_size=None) -> torch.Tensor:
    """The shape refitted to the 2D factors divided by the init's depth error that stances triangulated from a
    moving given camera give (:mod:`.shape_parallax`), as much of it as ``rule`` (a
    :class:`~.shape_parallax.ParallaxRule`) applies; ``b`` itself without that evidence. Sets ``res.depth_factor``,
    ``res.parallax``."""
    from .camera import FROM_ROOTS, camera_source
    from .shape_parallax import parallax_depth_factor

    if camera_source(seq) == FROM_ROOTS:
        res.parallax = "no parallax evidence: the camera is recovered from the roots (it moves with the init's depth)"
        return b
    T = seq.num_frames
    # stances need consecutive frames: blocks of them spread over a long sequence
    blk = 60
    idx = np.arange(T) if T <= max_frames else np.unique(np.concatenate(
        [np.arange(s, s + blk) for s in np.linspace(0, T - blk, max(max_frames // blk, 1)).round().astype(int)]))
    b0, ka = b, 1.0
    for _ in range(2):  # the ankle is the posed body's: measure again with the refit
        pd = parallax_depth_factor(seq, body, idx, betas=b, **rule.rays())
        if frame_size is not None and not pd.reason and len(frame_size) == T == len(idx):
            pd = _transported(pd, frame_size)
        if pd.reason:
            res.parallax = f"no parallax evidence: {pd.reason}"
            return b0
        ka = rule.applied(pd)
        if ka == 1.0:
            break
        b = refit(ka)
    if ka == 1.0:
        res.parallax = (f"{pd.stances} stances triangulated: the init's depth x{pd.factor:.3f}, within their own noise "
                        f"(±{pd.sigma:.1%}; the 2D estimate kept)")
        return b0
    res.depth_factor = float(ka)
    res.parallax = (f"{pd.stances} stances triangulated from the moving camera: the init's depth x{pd.factor:.3f} "
                    f"(±{pd.sigma:.1%}), x{ka:.3f} applied")
    return b
