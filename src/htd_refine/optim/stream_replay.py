"""Replaying a whole sequence through :class:`~htd_refine.optim.streaming.StreamingRefiner` (``refine --stream``).

:func:`sequence_frames` cuts a :class:`~htd_refine.sequence.MotionSequence` into the frames a live source would
push; :func:`replay` pushes them and collects what comes out, exactly ``latency`` frames late;
:func:`replay_result` wraps that as a :class:`~htd_refine.optim.refine.RefineResult`.
"""
from __future__ import annotations

import time
from typing import Optional, Union

import numpy as np

from ..cues.cues import Cues
from ..sequence import MotionSequence
from .refine import RefineConfig, RefineResult
from .streaming import CUE_FRAME_FIELDS, FRAME_KEYS, StreamingRefiner


def sequence_frames(seq: MotionSequence, cues: Optional[Cues] = None):
    """Per-frame dicts of a sequence for :meth:`StreamingRefiner.push` (cues sliced per frame as "given")."""
    T = seq.num_frames
    for i in range(T):
        f = {k: np.asarray(getattr(seq, k))[i] for k in FRAME_KEYS}
        if seq.kp2d is not None:
            f["kp2d"], f["kp2d_conf"] = seq.kp2d[i], seq.kp2d_conf[i]
        if cues is not None:
            for name, key in CUE_FRAME_FIELDS:
                v = getattr(cues, name)
                if v is not None:
                    f[key] = np.asarray(v)[i]
        yield f


def replay(
    seq: MotionSequence,
    body,
    cues: Union[Cues, str, None] = "pva",
    config: Optional[RefineConfig] = None,
    latency_s: float = 1.0,
    **kw,
) -> tuple[MotionSequence, StreamingRefiner]:
    """Stream ``seq`` through a :class:`StreamingRefiner`; returns (refined sequence, the refiner with its stats).

    cues: a :class:`Cues` (streamed per frame as "given"), "pva", or "none"/None.
    """
    mode = "given" if isinstance(cues, Cues) else ("none" if cues in (None, "none") else cues)
    sr = StreamingRefiner(
        body,
        seq.fps,
        latency_s,
        config=config,
        cues=mode,
        betas=seq.betas,
        family=seq.family,
        meta=seq.meta,
        image_size=seq.image_size,
        **kw,
    )
    out = []
    for f in sequence_frames(seq, cues if isinstance(cues, Cues) else None):
        out += sr.push(f)
    out += sr.flush()
    assert [f["frame"] for f in out] == list(range(seq.num_frames))
    arr = {k: np.stack([f[k] for f in out]) for k in FRAME_KEYS}
    refined = seq.replace(
        **{k: arr[k].astype(np.asarray(getattr(seq, k)).dtype) for k in FRAME_KEYS},
        meta={**seq.meta, "refined": {"streaming": sr.stats.as_dict()}},
    )
    return refined, sr


def replay_result(seq: MotionSequence, body, cues, config: RefineConfig, latency_s: float = 1.0, **kw) -> RefineResult:
    """:func:`replay` wrapped as a :class:`RefineResult` (what ``refine --stream`` writes and reports)."""
    t0 = time.perf_counter()
    cfg = config
    refined, sr = replay(seq, body, cues, cfg, latency_s, **kw)
    st = sr.stats.as_dict()
    return RefineResult(
        sequence=refined,
        history={},
        final={},
        initial={},
        final_before_postproc={},
        wall_time_s=time.perf_counter() - t0,
        scale=sr.stats.scale,
        iters=cfg.solver.iters,
        config={**cfg.as_dict(), "stream": {"latency_s": latency_s}},
        timings_s={"solve_s": st["solve_wall_s_total"], "pva_s": st["pva_wall_s_total"]},
        camera=_camera_info(seq, cfg, sr),
        solver={"name": f"streaming ({cfg.solver.method})", **st},
    )


def _camera_info(seq: MotionSequence, cfg: RefineConfig, sr: StreamingRefiner) -> dict:
    from .camera import camera_source, parse_camera_smoothing

    return {
        "camera_source": camera_source(seq),
        "camera_smoothing": str(parse_camera_smoothing(cfg.camera.smoothing)),
        "camera_smoothing_sigma_frames": float(sr._sigma or 0.0),
    }

__all__ = ["replay", "replay_result", "sequence_frames"]
