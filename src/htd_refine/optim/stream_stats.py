"""What a :class:`~htd_refine.optim.streaming.StreamingRefiner` did: solves, timings, seams, latency, scale."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class StreamStats:
    """What the refiner did: solves, their timings (s; ``cpu_s`` = this thread's CPU time), seams, latency."""

    latency_frames: int
    hop: int
    context: int
    solves: int = 0
    solve_wall_s: list = field(default_factory=list)
    solve_cpu_s: list = field(default_factory=list)
    window_frames: list = field(default_factory=list)
    #: accepted LM steps (full + chord) of each solve's refinement
    lm_steps: list = field(default_factory=list)
    pva_wall_s: float = 0.0
    #: frame index of the first frame each solve emitted (a seam between windows, except the first)
    seams: list = field(default_factory=list)
    #: for each emitted frame, the number of frames pushed when it came out (t + 1 + D while streaming)
    emitted_after: list = field(default_factory=list)
    #: the world scale of the latest frames; ``scale_first_window``: the first window's calibration
    scale: float = 1.0
    scale_first_window: float = 1.0
    #: the second calibration (:mod:`.stream_rescale`): scale, first frame it reaches ("frame"; the ramp's
    #: start), ramp_frames, calibrated_on_frames, reason; None until it has run
    rescale: Optional[dict] = None
    #: (CPU, wall) seconds of the second calibration (in the push of frame ``calibrated_on_frames − 1``)
    rescale_s: tuple = (0.0, 0.0)
    frames_in: int = 0

    def as_dict(self) -> dict:
        n = max(self.frames_in, 1)
        cpu, wall = float(sum(self.solve_cpu_s)) + self.rescale_s[0], float(sum(self.solve_wall_s)) + self.rescale_s[1]
        return {
            "latency_frames": self.latency_frames,
            "hop": self.hop,
            "context": self.context,
            "solves": self.solves,
            "window_frames_mean": float(np.mean(self.window_frames)) if self.window_frames else 0.0,
            # window solves and the second scale calibration
            "solve_wall_s_total": wall,
            "solve_cpu_s_total": cpu,
            "compute_ms_per_frame_wall": 1e3 * wall / n,
            "compute_ms_per_frame_cpu": 1e3 * cpu / n,
            "rescale_cpu_s": self.rescale_s[0],
            "pva_wall_s_total": self.pva_wall_s,
            "seams": list(self.seams),
            "scale": self.scale,
            "scale_first_window": self.scale_first_window,
            "rescale": None if self.rescale is None else dict(self.rescale),
            "frames": self.frames_in,
        }


__all__ = ["StreamStats"]
