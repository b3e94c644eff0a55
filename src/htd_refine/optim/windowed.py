"""Offline refinement of any length in bounded memory: overlapping windows solved in turn.

The whole-sequence solve (:func:`htd_refine.optim.refine.refine`) holds per-frame Jacobian blocks,
the banded Gauss–Newton matrix and the contact IK's system for every frame at once: about
0.53 MB per frame with the LM solver (10.6 GB at 20,000 frames, 57 GB for an hour at 30 fps).
:func:`refine_windowed` holds them for one window at a time, so its memory is that of one
window plus the input and output arrays themselves (about 2 KB per frame).

How (the streaming refiner's seam rule, :mod:`htd_refine.optim.streaming`, offline):

* Once, over the whole sequence, as the whole-sequence solve does them: **scale calibration**
  (the body posed in chunks of :data:`CHUNK` frames, no graph), the **camera policy** and the
  **joint-camera-refinement decision** (the tripod rule looks at the whole trajectory). The cues
  (PVA-Net runs in its own 120-frame windows, :func:`htd_refine.cues.windows.run_model`) are
  computed once and sliced per window.
* The frames are cut into consecutive **commit ranges** of ``window`` frames (the last range
  takes a remainder shorter than half a window). Range ``[t, e)`` is solved in the window
  ``[t − context, e + lookahead)``: its first ``context`` frames are the previous range's
  committed output, **pinned** (``RefineConfig.streaming.fixed_frames``: held exactly, context for E_V, E_A
  and E_jerk, untouched by the solver and the contact IK), so the first new frame continues the
  committed motion and the seam adds no jitter; the ``lookahead`` frames after ``e`` give the
  range's last frames the future their whole-sequence solution sees, and are then dropped.
* **Warm start** (``RefineConfig.streaming.warm_start``): the look-ahead frames the previous window solved
  start there, the others at the input; the energy's prior stays on the input.
* **Contacts**: the contact lock runs forward from the window's first (pinned) frame, so a foot
  planted before the seam stays planted after it.
* **Joint camera refinement**: decided once; a window refines its new frames' camera
  corrections, and the pinned frames carry the committed (corrected) camera.

``window="auto"`` (the default of ``htd-refine refine --window``) solves whole sequences of up to
:data:`AUTO_MAX_WHOLE` frames as one piece (bit-identical to :func:`refine`) and longer ones in
windows of :data:`DEFAULT_WINDOW` frames. At 10,000 frames the windowed and whole-sequence
solves agree within 0.5 % on MPJAE, WA-MPJPE and FS (``python benchmarks/long_refine.py
--compare 10000``, docs/optimizer.md).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from typing import Optional, Union

import numpy as np
import torch

from ..core.errors import InputError
from ..cues.cues import Cues
from ..sequence import MotionSequence
from .config import StreamingConfig
from .preprocess import camera_step
from .refine import PARAMS, RefineConfig, RefineResult, _betas, refine
from .scale import ScaleResult, apply_scale, estimate_scale

#: frames committed per window (solved with ``context`` pinned frames before and ``lookahead`` after)
DEFAULT_WINDOW = 1000
#: look-ahead frames per window (2 s at 30 fps), solved and dropped
DEFAULT_LOOKAHEAD = 60
#: pinned frames of committed output at the start of each window (E_jerk spans 4 frames: ≥ 3)
DEFAULT_CONTEXT = 8
#: ``window="auto"``: sequences up to this many frames are solved whole
AUTO_MAX_WHOLE = 1500
#: frames posed at once when the whole sequence is posed without a graph (scale calibration)
CHUNK = 4096
#: memory of the whole-sequence solve, bytes per frame, measured on the 2-core container (torch 2.13.0
#: CPU): "lm" from ``htd-refine refine`` peak RSS at 1,000 and 10,000 frames (1.04 / 5.57 GB,
#: ``python benchmarks/long_refine.py --compare 10000``) and refine()'s peak over imports at
#: 1,000-20,000 frames (0.73 / 2.6 / 10.6 GB, ``benchmarks/refine_speed.py``); "adam" (one autograd
#: graph at a time) from ``benchmarks/refine_speed.py --one N adam --iters 3`` at 1,000 / 3,000 frames
#: (117 / 193 MB over imports, contact IK included)
BYTES_PER_FRAME = {"lm": 0.53e6, "adam": 0.04e6}
#: what a process holds besides the solve (imports, torch, the shipped PVA-Net, inputs), bytes
BASE_BYTES = 0.5e9

CAMERA = ("R_w2c", "t_w2c", "K")


@dataclass
class WindowPlan:
    """Window ``i`` solves frames ``[start[i], stop[i])`` and commits ``[commit[i], commit_end[i])``."""

    start: list
    commit: list
    commit_end: list
    stop: list

    def __len__(self) -> int:
        return len(self.commit)


def parse_window(value) -> Union[str, int]:
    """``--window`` value: "auto", "off" or a number of frames (≥ 30)."""
    key = str(value).strip().lower()
    if key in ("auto", "off"):
        return key
    try:
        n = int(key)
    except ValueError:
        raise ValueError(f"--window must be auto, off or a number of frames, got {value!r}") from None
    if n < 30:
        raise ValueError(f"--window must be at least 30 frames, got {n}")
    return n


def window_size(T: int, window="auto") -> Optional[int]:
    """Frames committed per window for a ``T``-frame sequence under ``window``; None = one piece."""
    w = parse_window(window)
    if w == "off":
        return None
    if w == "auto":
        return None if T <= AUTO_MAX_WHOLE else DEFAULT_WINDOW
    return None if T <= w + w // 2 else w


def plan_windows(T: int, window: int, lookahead: int = DEFAULT_LOOKAHEAD, context: int = DEFAULT_CONTEXT) -> WindowPlan:
    """Consecutive commit ranges of ``window`` frames (a remainder under half a window joins the last)."""
    if window < 1:
        raise ValueError(f"window must be ≥ 1 frame, got {window}")
    edges = list(range(0, T, window)) + [T]
    if len(edges) > 2 and edges[-1] - edges[-2] < window // 2:
        del edges[-2]
    commit, commit_end = edges[:-1], edges[1:]
    start = [max(0, t - context) for t in commit]
    stop = [min(T, e + lookahead) for e in commit_end]
    return WindowPlan(start, commit, commit_end, stop)


# ---------------------------------------------------------------------------------------
# memory
# ---------------------------------------------------------------------------------------
def estimate_whole_bytes(T: int, solver: str = "lm") -> float:
    """Peak memory (bytes) of solving ``T`` frames as one piece, from the measured per-frame figure."""
    return BASE_BYTES + BYTES_PER_FRAME.get(solver, BYTES_PER_FRAME["lm"]) * T


def available_bytes() -> Optional[float]:
    """Memory this process may still use: MemAvailable, capped by a cgroup limit; None if unknown."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    v1 = "/sys/fs/cgroup/memory/memory."
    for lim_p, use_p in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         (v1 + "limit_in_bytes", v1 + "usage_in_bytes")):
        try:
            with open(lim_p) as f:
                lim = f.read().strip()
            with open(use_p) as f:
                use = float(f.read().strip())
        except (OSError, ValueError):
            continue
        if lim.isdigit() and float(lim) < 2**60:
            room = float(lim) - use
            avail = room if avail is None else min(avail, room)
        break
    env = os.environ.get("HTD_REFINE_MEMORY_LIMIT_GB")  # tests and shared machines: a stated budget
    if env:
        try:
            avail = float(env) * 1e9
        except ValueError:
            pass
    return avail


def check_fits(T: int, window="auto", solver: str = "lm", source: str = "input") -> None:
    """Raise :class:`InputError` before any work when ``window`` asks for one piece that cannot fit."""
    if window_size(T, window) is not None or parse_window(window) == "auto":
        return
    need = estimate_whole_bytes(T, solver)
    have = available_bytes()
    if have is not None and need > have:
        raise InputError(
            f"{source}: --window off would refine {T:,} frames as one piece, which needs about {need / 1e9:.1f} GB "
            f"of memory ({BYTES_PER_FRAME.get(solver, BYTES_PER_FRAME['lm']) / 1e6:.2f} MB per frame with the "
            f"{solver} solver); {have / 1e9:.1f} GB are available. Use --window auto (windows of {DEFAULT_WINDOW} "
            f"frames, bounded memory) or a shorter input"
        )


# ---------------------------------------------------------------------------------------
# whole-sequence pre-processing, in chunks
# ---------------------------------------------------------------------------------------
def _posed_chunks(body, seq: MotionSequence, betas, device, dtype):
    """(coco17 (T,17,3), pelvis (T,3)) of the sequence, posed :data:`CHUNK` frames at a time."""
    coco, pel = [], []
    with torch.no_grad():
        for s in range(0, seq.num_frames, CHUNK):
            sl = slice(s, s + CHUNK)
            g = torch.as_tensor(np.asarray(seq.global_orient[sl]), dtype=dtype, device=device)
            p = torch.as_tensor(np.asarray(seq.body_pose[sl]), dtype=dtype, device=device)
            t = torch.as_tensor(np.asarray(seq.transl[sl]), dtype=dtype, device=device)
            o = body(g, p, t, betas)
            coco.append(o.coco17)
            pel.append(o.joints[:, 0])
    return torch.cat(coco), torch.cat(pel)


def calibrate_scale(seq: MotionSequence, body, cues: Cues, config: RefineConfig, device, dtype):
    """(scaled sequence, ScaleResult): :func:`refine`'s scale calibration over the whole sequence, posed in chunks."""
    res = ScaleResult(mode=config.scale.mode, reason="no velocity cues" if cues.vel is None else "disabled")
    if not (config.scale.calibration and cues.vel is not None):
        return seq, res
    betas = _betas(body, seq, device, dtype)
    coco, pel = _posed_chunks(body, seq, betas, device, dtype)
    R = torch.as_tensor(np.asarray(seq.R_w2c), dtype=dtype, device=device)
    t = torch.as_tensor(np.asarray(seq.t_w2c), dtype=dtype, device=device)
    K = torch.as_tensor(np.asarray(seq.K), dtype=dtype, device=device)
    vc = None if cues.vel_conf is None else torch.as_tensor(cues.vel_conf)
    res = estimate_scale(
        coco,
        pel,
        R,
        t,
        torch.as_tensor(cues.vel),
        float(seq.fps),
        vc,
        mode=config.scale.mode,
        kp2d=cues.kp2d,
        kp2d_conf=cues.kp2d_conf,
        K=K,
    )
    J0 = body.rest_pelvis(betas).detach().cpu().numpy()
    return apply_scale(seq, J0, res.scale, config.scale.mode), res


def _slice_seq(seq: MotionSequence, a: int, b: int) -> MotionSequence:
    sl = slice(a, b)
    return seq.replace(
        global_orient=seq.global_orient[sl],
        body_pose=seq.body_pose[sl],
        transl=seq.transl[sl],
        R_w2c=seq.R_w2c[sl],
        t_w2c=seq.t_w2c[sl],
        K=seq.K[sl],
        kp2d=None if seq.kp2d is None else seq.kp2d[sl],
        kp2d_conf=None if seq.kp2d_conf is None else seq.kp2d_conf[sl],
    )


def _slice_cues(cues: Cues, a: int, b: int) -> Cues:
    kw = {
        k: (None if getattr(cues, k) is None else np.asarray(getattr(cues, k))[a:b])
        for k in ("kp2d", "kp2d_conf", "vel", "acc", "vel_conf", "acc_conf")
    }
    return Cues(fps=cues.fps, meta=dict(cues.meta), **kw)


# ---------------------------------------------------------------------------------------
# the windowed solve
# ---------------------------------------------------------------------------------------
def _solve_windows(
    seq: MotionSequence, body, cues: Cues, cfg0: RefineConfig, plan: WindowPlan, out: dict, progress: bool, label: str
):
    """Refine every window of ``plan`` in turn, committing into ``out`` (arrays of PARAMS and t_w2c, in place);
    returns (per-window summaries, committed-frame-weighted sums of the initial and final energy terms)."""
    from ..core.progress import Progress

    windows, initial, final = [], {}, {}
    sol: dict = {}  # the previous window's solution of the frames after its commit range (warm start)
    bar = Progress(progress, len(plan), label)
    for i in range(len(plan)):
        a, t, e, b = plan.start[i], plan.commit[i], plan.commit_end[i], plan.stop[i]
        k = t - a
        w = _slice_seq(seq, a, b)
        if k:  # pinned frames: the committed output (and its camera)
            w = w.replace(
                **{
                    key: np.concatenate((out[key][a:t], np.asarray(getattr(w, key))[k:])).astype(
                        np.asarray(getattr(w, key)).dtype
                    )
                    for key in PARAMS + ("t_w2c",)
                }
            )
        warm = {key: np.array(getattr(w, key)) for key in PARAMS}
        for key in PARAMS:
            if key in sol:
                s0, arr = sol[key]
                lo, hi = max(t, s0), min(b, s0 + len(arr))
                if hi > lo:
                    warm[key][lo - a : hi - a] = arr[lo - s0 : hi - s0]
        cfg = replace(cfg0, streaming=StreamingConfig(fixed_frames=k, warm_start=warm if sol else None))
        c0 = time.process_time()
        res = refine(w, body, _slice_cues(cues, a, b), cfg)
        rs = res.sequence
        for key in PARAMS + ("t_w2c",):
            out[key][t:e] = np.asarray(getattr(rs, key))[k : k + e - t]
        sol = {key: (e, np.array(np.asarray(getattr(rs, key))[k + e - t :])) for key in PARAMS}
        m = e - t
        for acc, src in ((initial, res.initial), (final, res.final)):
            for key, v in src.items():
                acc[key] = acc.get(key, 0.0) + m * float(v)
        windows.append(
            {
                "frames": [a, b],
                "commit": [t, e],
                "iters": res.iters,
                "seconds": round(res.wall_time_s, 3),
                "cpu_s": round(time.process_time() - c0, 3),
                "stop": res.solver.get("stop"),
                "ik_iters": res.contact.get("ik_iters"),
            }
        )
        del res, rs, w
        bar.update(i, lambda: {"frames done": e}, refresh=True)
    bar.close()
    return windows, initial, final


def _windowed_result(
    seq: MotionSequence,
    outseq: MotionSequence,
    config: RefineConfig,
    plan,
    windows: list,
    initial: dict,
    final: dict,
    scale_res,
    camera_info,
    t0: float,
    t_scale: float,
    n: int,
    lookahead: int,
    context: int,
) -> RefineResult:
    """The assembled windows as a :class:`RefineResult` (before the guard): plan, summaries, meta."""
    wall = time.perf_counter() - t0
    info = {
        "name": f"windowed ({config.solver.method})",
        "window": n,
        "lookahead": lookahead,
        "context": context,
        "windows": len(plan),
        "iters": int(sum(x["iters"] for x in windows)),
        "per_window": windows,
    }
    outseq = outseq.replace(
        meta={
            **seq.meta,
            "refined": {
                "solver": config.solver.method,
                "iters": info["iters"],
                "scale": scale_res.scale,
                "postproc": config.postproc,
                "energy_final": final,
                "camera": camera_info,
                "window": {k: info[k] for k in ("window", "lookahead", "context", "windows")},
            },
        }
    )
    return RefineResult(
        sequence=outseq,
        history={},
        final=final,
        initial=initial,
        final_before_postproc={},
        wall_time_s=wall,
        scale=scale_res.scale,
        iters=info["iters"],
        scale_info=scale_res.as_dict(),
        contact={},
        config={**config.as_dict(), "window": info["window"]},
        timings_s={"scale_s": t_scale, "windows_s": wall - t_scale},
        camera=camera_info,
        solver=info,
    )


def refine_windowed(
    seq: MotionSequence,
    body,
    cues: Optional[Cues] = None,
    config: Optional[RefineConfig] = None,
    window: Union[str, int] = "auto",
    lookahead: int = DEFAULT_LOOKAHEAD,
    context: int = DEFAULT_CONTEXT,
) -> RefineResult:
    """Refine ``seq`` in overlapping windows (see the module docstring); one piece when ``window`` says so.

    Returns a :class:`RefineResult` like :func:`refine`'s: the refined sequence; ``solver`` holds
    the plan and one summary per window; ``initial`` / ``final`` are the energies' means over
    windows, weighted by committed frames (each window's energy is itself per frame).
    """
    config = config or RefineConfig()
    cues = cues if cues is not None else Cues(fps=seq.fps)
    T = seq.num_frames
    n = window_size(T, window)
    if n is None:
        return refine(seq, body, cues, config)
    if config.streaming.fixed_frames or config.streaming.warm_start is not None:
        raise ValueError("refine_windowed: fixed_frames / warm_start are set per window")
    context = max(3, int(context))
    lookahead = max(0, int(lookahead))
    t0 = time.perf_counter()
    cues.check_against(T, float(seq.fps), cues.meta.get("source"))
    device = torch.device(config.device) if config.device is not None else body.device
    dtype = config.dtype or body.dtype
    body = body.to(device=device, dtype=dtype)

    seq, scale_res = calibrate_scale(seq, body, cues, config, device, dtype)
    t_scale = time.perf_counter() - t0
    seq, camera_info, refine_cam, _ = camera_step(seq, config)  # as refine() does; nothing runs with iters=0

    plan = plan_windows(T, n, lookahead, context)
    out = {k: np.array(getattr(seq, k)) for k in PARAMS + ("t_w2c",)}  # committed output, filled window by window
    # per window: no result guard (the assembled motion is judged once below) and no robust start (a
    # per-window start would move each window's init differently; not applied to windowed solves yet)
    cfg0 = replace(
        config,
        scale=replace(config.scale, calibration=False),
        camera=replace(config.camera, smoothing=0.0, refine="on" if refine_cam else "off"),
        progress=False,
        guard=False,
        robust_start="off",
    )
    label = f"refine ({config.solver.method}, {len(plan)} windows of {n}) {T} frames"
    windows, initial, final = _solve_windows(seq, body, cues, cfg0, plan, out, config.progress, label)
    initial = {key: v / T for key, v in initial.items()}
    final = {key: v / T for key, v in final.items()}
    changes = {key: out[key].astype(np.asarray(getattr(seq, key)).dtype) for key in PARAMS + ("t_w2c",)}
    if not refine_cam:
        changes.pop("t_w2c")  # the input camera, bit for bit
    outseq = seq.replace(**changes)
    result = _windowed_result(
        seq, outseq, config, plan, windows, initial, final, scale_res, camera_info, t0, t_scale, n, lookahead, context
    )
    if config.guard and config.solver.iters > 0:  # the whole assembled motion judged against the input (optim/guard.py)
        from .guard import guard_result

        result = guard_result(seq, body, cues, result, replace(config, progress=False), refine=refine)
    return result


__all__ = [
    "refine_windowed",
    "plan_windows",
    "window_size",
    "parse_window",
    "check_fits",
    "estimate_whole_bytes",
    "available_bytes",
    "calibrate_scale",
    "WindowPlan",
    "DEFAULT_WINDOW",
    "AUTO_MAX_WHOLE",
]
