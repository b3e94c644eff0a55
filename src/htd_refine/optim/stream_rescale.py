"""The stream's scale calibration: the probe, and the second calibration once ``SCALE_LONG_CLIP_S`` has arrived.

The stream calibrates the layout scale on its first window (frames ``0..D``, 1 s at the default latency), where
the offline rules for short clips (:mod:`.scale_guard`: under ``SCALE_MIN_CLIP_S`` no scale at all, under
``SCALE_LONG_CLIP_S`` more evidence) nearly always decline. So it calibrates once more, with the same offline
rules, on frames ``0..b`` when ``b + 1`` reaches ``SCALE_LONG_CLIP_S`` (:func:`recalibration_frames`), and applies
the new scale only to frames not yet emitted.

Why a ramp (:class:`LayoutRamp`), not a similarity about one point: a layout scale changes the distance between the
camera and the body. Scaled about the last emitted camera centre, the next frame's body would jump along its ray by
``(s − 1) × depth`` (about 0.8 m at a ×0.8 scale and 4 m); scaled about its pelvis, the camera would. The ramp keeps
the body's world path continuous — each frame's pelvis step is the input step times that frame's scale ratio — and
eases the ratio from 1 to ``s_new / s_old`` (smoothstep) over the ``D`` frames buffered at the switch, so the camera
takes up the change in depth over the latency (1 s). From the ramp's end on the map is one similarity again.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..conventions import camera_centres
from .config import StreamingConfig
from .scale_guard import SCALE_LONG_CLIP_S


def recalibration_frames(fps: float, long_clip_s: float = SCALE_LONG_CLIP_S) -> int:
    """Frames buffered when the stream calibrates again: the offline long-clip length (120 at 30 fps)."""
    return int(np.ceil(long_clip_s * float(fps) - 1e-9))


def probe_scale(seq, body, cues, config, refine) -> tuple[float, dict]:
    """The offline scale calibration on ``seq`` (unscaled input) without a solve: ``(scale, scale_info)``."""
    probe_cfg = replace(
        config,
        solver=replace(config.solver, iters=0),
        postproc=False,
        camera=replace(config.camera, smoothing=0.0),
        streaming=StreamingConfig(),
        progress=False,
    )
    probe = refine(seq, body, cues, probe_cfg)
    return float(probe.scale), dict(probe.scale_info or {})


def with_input(f: dict) -> dict:
    """A stream frame ``f`` with its unscaled input's ``transl`` / ``t_w2c`` kept as ``_transl0`` / ``_t_w2c0``
    (what PVA-Net's init stream and the second calibration read), unless it carries them already."""
    return {"_transl0": f["transl"], "_t_w2c0": f["t_w2c"], **f}


def _centre(f: dict) -> np.ndarray:
    return camera_centres(f["R_w2c"], f["t_w2c"])


@dataclass
class LayoutRamp:
    """Per-frame layout of the frames from ``start`` on (world m, from the layout the stream had before).

    Frame ``i``'s pelvis is ``p'_i = p'_{i−1} + r_i (p_i − p_{i−1})`` (``p_i`` its input pelvis) from ``p'_e =
    q_e``, the last emitted frame's refined pelvis; its camera centre ``p'_i + r_i (C_i − p_i) + (1 − w_i) δ``.
    ``r_i`` eases (smoothstep ``w_i``) from ``ratio0`` — the emitted frame's camera-to-pelvis distance over its
    input's, what the solve had already corrected — to ``ratio`` over ``frames`` frames; ``δ`` is the rest of the
    emitted camera centre's offset (so frame ``e`` maps onto what was emitted, camera and body).
    """

    start: int
    frames: int
    ratio0: float
    ratio: float
    prev: tuple  # (p_{i-1}, p'_{i-1}) of the last frame mapped
    cam_offset: np.ndarray
    next: int = field(default=-1)

    def __post_init__(self):
        if self.next < 0:
            self.next = self.start

    @classmethod
    def at_switch(cls, start: int, frames: int, ratio: float, inp: dict, out: dict, J0: np.ndarray) -> "LayoutRamp":
        """The ramp after frame ``start − 1``: ``inp`` its input (the old layout), ``out`` what was emitted."""
        p, q = inp["transl"] + J0, out["transl"] + J0
        v, vo = p - _centre(inp), q - _centre(out)
        r0 = float(vo @ v / max(float(v @ v), 1e-12))
        return cls(start, frames, r0, float(ratio), (p, q), vo - r0 * v)

    def weight(self, i: int) -> float:
        u = 1.0 if self.frames <= 0 else min(1.0, max(0.0, (i - self.start + 1) / float(self.frames)))
        return u * u * (3.0 - 2.0 * u)

    def ratio_at(self, i: int) -> float:
        return self.ratio0 + (self.ratio - self.ratio0) * self.weight(i)

    def map_frame(self, f: dict, J0: np.ndarray) -> dict:
        """The next frame (index ``self.next``) in the new layout (rotations unchanged)."""
        i = self.next
        r, w = self.ratio_at(i), self.weight(i)
        p = f["transl"] + J0
        ps = self.prev[1] + r * (p - self.prev[0])
        self.prev, self.next = (p, ps), i + 1
        C = ps + r * (_centre(f) - p) - (1.0 - w) * self.cam_offset
        return dict(f, transl=ps - J0, t_w2c=-f["R_w2c"] @ C)


__all__ = ["LayoutRamp", "probe_scale", "recalibration_frames", "with_input"]
