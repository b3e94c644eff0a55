"""The result guard: never hand back a motion that is worse than its input as a plain success.

After refinement, the result is compared with the input on what the input itself can judge
(:func:`judge`; no ground truth):

* **finite**: every parameter and joint of the result is finite;
* **reprojection**: the confidence-weighted mean pixel distance of the projected COCO-17 joints
  to the input's 2D keypoints, each motion through the camera it carries (median and mean over
  frames; a joint behind the camera counts 10⁴ px); the result's must not exceed the input's by
  more than ``REPROJ_TOL`` (2 %) plus ``REPROJ_SLACK_PX`` (0.1 px);
* **cue agreement**: the mean confidence-weighted residual of the camera-space joint velocities
  against the velocity cue must not exceed the input's by more than ``VEL_TOL`` (25 %) plus
  ``VEL_SLACK_MPS`` (0.05 m/s): PVA-Net reads the init's own dynamics, so the init agrees with its cues
  closely (0.058 m/s on the real GVHMR demo 1) and a good refinement may move a little away from them
  (0.062 m/s there, while reprojection fell from 28 to 8 px and jitter from 6.4 to 2.5);
* **jitter**: the world jitter (10 m/s³) must stay below ``JITTER_FACTOR`` × the input's plus
  ``JITTER_SLACK`` (an over-smoothed input, as GVHMR's, may get some of its dynamics back; an
  exploded one, 67 → 5,200, may not);
* **pose change**: the mean change of the COCO-17 joints about their centroid (camera space, m) from the
  input to the result must stay below ``POSE_CHANGE_M`` (0.2 m; a refinement corrects a pose by a few
  centimetres, up to 0.16 m on a Human3R-like init under a ×1.86 layout; fitting the keypoints of
  another person, arms up instead of down, changes it by more);
* **root displacement**: the path length of the (5-frame box-smoothed) pelvis must stay below
  ``TRAVEL_FACTOR`` × the input's (× the applied scale when it is larger) plus ``TRAVEL_SLACK_M``.

:func:`guarded_refine` (what :func:`~htd_refine.optim.refine.refine` runs by default): refine; when a
layout scale was applied, refine once more without it and keep the rescaled result only if the solve's
energy is clearly lower (:mod:`.scale_check`; not for a short clip's scale that keypoint size and image
motion agreed on, :mod:`.scale_motion`); on a short moving clip whose declined scale forced the start, keep
the uncalibrated run where its planted feet slide clearly less (:mod:`.scale_declined`); if a check fails, retry
with the robust settings (robust start forced: camera-space alignment and the Geman–McClure approach, and a
scale calibration that was applied dropped; or, when the start had been moved, without the move); if the retry
fails too, **fall back to the input** (unchanged, bit for bit) with ``status = "fallback_init"``.
``RefineResult.guard`` holds ``status`` ("ok", "uncertain", "retried", "fallback_init"), the checks of every
attempt and the reasons; "uncertain" is a run that passed but whose post-solve checks' two runs disagree where the
input could not judge them (:mod:`.guard_uncertain`), or, on a short moving clip, whose root path left the input's
where the planted feet do not back the move (:mod:`.guard_path`); the refined motion is written. A retry of a run that
passes, keeping whichever run the input judges better, was measured and not built: over the 193 stress tasks
with a scale (seeds 0–4) the unscaled run's lower reprojection picked the worse world motion 12 times in 15 and
took the clips over a limit from 4 to 11 (docs/benchmark.md, sixth pass). ``refine`` writes the status into the
output npz (``guard_status``) and the report, ``batch`` into its manifest (``refine_status``), and prints one
``warning:`` line on stderr for anything but "ok" (the exit code stays 0: the written file is the input's motion,
or for "uncertain" the refined one, both valid).
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional

import numpy as np

from ..conventions import world_to_camera
from ..sequence import MotionSequence
from .scale_check import check_scale
from .scale_declined import check_declined

REPROJ_TOL = 0.02
#: px: a reprojection change below this is numerical noise, not a worse fit (an exact input at 2e-5 px that
#: came back at 0.0015 px fell back to its input; keypoint detectors err by pixels)
REPROJ_SLACK_PX = 0.1
VEL_TOL = 0.25
VEL_SLACK_MPS = 0.05
JITTER_FACTOR = 2.0
JITTER_SLACK = 5.0  # 10 m/s³
TRAVEL_FACTOR = 2.0
TRAVEL_SLACK_M = 0.5
POSE_CHANGE_M = 0.2
STATUSES = ("ok", "uncertain", "retried", "fallback_init")


def skate_applies(seq: MotionSequence, config, moving: Optional[bool] = None) -> bool:
    """Whether the post-solve check judges an applied scale by the planted feet (:mod:`.scale_skate`): a clip under
    ``SCALE_LONG_CLIP_S`` whose camera centre travels ``STATIC_CAMERA_M`` or more, with ``scale.skate_check`` on.
    ``moving``: :func:`short_moving` of ``seq`` where the caller has it already."""
    if not getattr(config.scale, "skate_check", True):
        return False
    return short_moving(seq) if moving is None else bool(moving)


def short_moving(seq: MotionSequence) -> bool:
    """A clip under ``SCALE_LONG_CLIP_S`` whose camera centre travels ``STATIC_CAMERA_M`` or more: where the planted
    feet judge the layout (:mod:`.scale_skate`)."""
    from .scale_guard import SCALE_LONG_CLIP_S, STATIC_CAMERA_M, camera_travel_m

    if seq.num_frames / float(seq.fps) >= SCALE_LONG_CLIP_S:
        return False
    return camera_travel_m(seq.R_w2c, seq.t_w2c) >= STATIC_CAMERA_M


def _coco_cam(body, seq: MotionSequence):
    from ..body import pose_sequence

    o = pose_sequence(body, seq)
    R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
    coco = o.coco17.detach().cpu().double().numpy()
    joints = o.joints.detach().cpu().double().numpy()
    return world_to_camera(coco, R, t), joints


def figures(seq: MotionSequence, body, cues) -> dict:
    """What the input can judge of one motion (module docstring); NaN where a cue is missing."""
    return _figures(seq, body, cues)[0]


def _figures(seq: MotionSequence, body, cues) -> tuple[dict, Optional[np.ndarray]]:
    """:func:`figures` and the camera-space COCO-17 joints it computed (None where the parameters are not finite),
    so that :func:`_judge`'s pose change reuses both motions' instead of running the body twice more (issue 22:
    two 1,000-frame body passes, ≈ 27 ms of the main thread)."""
    from ..metrics import jitter
    from .robust_start import keypoint_misfit

    out: dict = {}
    arrays = [
        np.asarray(getattr(seq, k), np.float64) for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c")
    ]
    finite = all(np.isfinite(a).all() for a in arrays)
    Jc, joints = _coco_cam(body, seq) if finite else (None, None)
    finite = finite and bool(np.isfinite(Jc).all() and np.isfinite(joints).all())
    out["finite"] = finite
    if not finite:
        return out, Jc
    if cues is not None and cues.kp2d is not None:
        kp = np.asarray(cues.kp2d, np.float64)
        conf = np.ones(kp.shape[:2]) if cues.kp2d_conf is None else np.asarray(cues.kp2d_conf, np.float64)
        e, _, good = keypoint_misfit(Jc, np.asarray(seq.K, np.float64), kp, conf)
        if good.any():
            out["reprojection_px_median"] = float(np.nanmedian(e))
            out["reprojection_px_mean"] = float(np.nanmean(e))
    if cues is not None and cues.vel is not None:
        v = np.diff(Jc, axis=0) * float(seq.fps)
        vh = np.asarray(cues.vel, np.float64)[1:]
        c = np.ones(vh.shape[:2]) if cues.vel_conf is None else np.asarray(cues.vel_conf, np.float64)[1:]
        ok = np.isfinite(vh).all(-1) & np.isfinite(c)
        w = np.where(ok, c, 0.0)
        if w.sum() > 0:
            r = np.linalg.norm(np.nan_to_num(v - vh), axis=-1)
            out["velocity_residual_mps"] = float((r * w).sum() / w.sum())
    if joints.shape[0] >= 4:
        out["jitter"] = float(jitter(joints, float(seq.fps)))
    pel = joints[:, 0]
    k = min(5, pel.shape[0])
    sm = np.stack([np.convolve(pel[:, i], np.ones(k) / k, mode="valid") for i in range(3)], -1)
    out["root_travel_m"] = float(np.linalg.norm(np.diff(sm, axis=0), axis=-1).sum())
    return out, Jc


def pose_change(a: MotionSequence, b: MotionSequence, body) -> float:
    """Mean distance (m) between the centroid-relative camera-space COCO-17 joints of two motions."""
    return _pose_change(_coco_cam(body, a)[0], _coco_cam(body, b)[0])


def _pose_change(Ja: np.ndarray, Jb: np.ndarray) -> float:
    """:func:`pose_change` of two motions' camera-space COCO-17 joints (T, 17, 3)."""
    d = (Ja - Ja.mean(1, keepdims=True)) - (Jb - Jb.mean(1, keepdims=True))
    v = float(np.linalg.norm(d, axis=-1).mean())
    return v if np.isfinite(v) else float("inf")


def _judge(seq, before, res, body, cues, coco_before: Optional[np.ndarray] = None) -> tuple[dict, list]:
    """The result's figures and failed checks against ``before`` (the input's); ``coco_before``: the input's
    camera-space COCO-17 joints where :func:`_figures` gave them (else computed again, the same values)."""
    fig, coco = _figures(res.sequence, body, cues)
    fails = compare(before, fig, res.scale)
    if fig.get("finite"):
        Ja = coco_before if coco_before is not None else _coco_cam(body, seq)[0]
        fig["pose_change_m"] = _pose_change(Ja, coco)
        if fig["pose_change_m"] > POSE_CHANGE_M:
            fails.append(f"pose changed by {fig['pose_change_m']:.3f} m (another body?)")
    return fig, fails


def compare(before: dict, after: dict, scale: float = 1.0) -> list[str]:
    """The checks ``after`` fails against ``before`` (empty: no worse); see the module docstring."""
    fails = []
    if not after.get("finite", False):
        return ["non-finite values"]
    for key, tol, slack, what in (
        ("reprojection_px_median", REPROJ_TOL, REPROJ_SLACK_PX, "reprojection (median)"),
        ("reprojection_px_mean", REPROJ_TOL, REPROJ_SLACK_PX, "reprojection (mean)"),
        ("velocity_residual_mps", VEL_TOL, VEL_SLACK_MPS, "velocity-cue residual"),
    ):
        b, a = before.get(key), after.get(key)
        if b is not None and a is not None and np.isfinite(b) and a > b * (1 + tol) + slack:
            fails.append(f"{what} {b:.3g} -> {a:.3g}")
    b, a = before.get("jitter"), after.get("jitter")
    if b is not None and a is not None and a > JITTER_FACTOR * b + JITTER_SLACK:
        fails.append(f"jitter {b:.3g} -> {a:.3g}")
    b, a = before.get("root_travel_m"), after.get("root_travel_m")
    if b is not None and a is not None and a > TRAVEL_FACTOR * max(1.0, scale) * b + TRAVEL_SLACK_M:
        fails.append(f"root travel {b:.3g} -> {a:.3g} m")
    return fails


def _attempt(name: str, res, fig: dict, fails: list) -> dict:
    return {
        "attempt": name,
        "figures": fig,
        "failed": fails,
        "scale": float(res.scale) if res is not None else 1.0,
        "scale_reason": (res.scale_info or {}).get("reason", "") if res is not None else "",
        "start_applied": bool((res.start if res is not None else {}).get("applied", False)),
    }


def fallback_result(seq: MotionSequence, body, cues, config, t0: float, refine):
    """The input as the result (no optimisation, no post-processing, no scale): the same motion, bit for bit.

    ``refine`` is :func:`htd_refine.optim.refine.refine`, passed in: it calls this module (the guard is its
    default), so importing it here would make a cycle.
    """
    res = refine(
        seq,
        body,
        cues,
        replace(
            config,
            guard=False,
            postproc=False,
            solver=replace(config.solver, iters=0),
            scale=replace(config.scale, calibration=False),
        ),
    )
    res.wall_time_s = time.perf_counter() - t0
    return res


def guarded_refine(seq: MotionSequence, body, cues, config, refine):
    """:func:`~htd_refine.optim.refine.refine` (passed as ``refine``) with the result guard (module docstring)."""
    t0 = time.perf_counter()
    base = replace(config, guard=False)
    st = config.streaming
    if st.fixed_frames > 0 or st.warm_start is not None:  # a streaming window: judged as a whole stream
        return refine(seq, body, cues, base)
    before, coco_before = _figures(seq, body, cues)
    res = refine(seq, body, cues, base)
    # a scale must lower the solve's energy, and on a short moving clip keep the planted feet still
    moving = short_moving(seq)
    res, scale_check = check_scale(seq, body, cues, base, res, refine, skate=skate_applies(seq, base, moving))
    # so must the start a declined scale forced (:mod:`.scale_declined`)
    res, declined_check = check_declined(seq, body, cues, base, res, refine, skate=moving)
    fig, fails = _judge(seq, before, res, body, cues, coco_before)
    attempts = [_attempt("default", res, fig, fails)]
    if not fails:
        res.guard = {"status": "ok", "input": before, "attempts": attempts,
                     **({"scale_check": scale_check} if scale_check else {}),
                     **({"declined_check": declined_check} if declined_check else {})}
        _mark_uncertain(res.guard)
        _mark_path_move(res.guard, body, seq, res)
        return res
    if res.scale != 1.0:  # a rescaled layout may be the culprit: drop it, force the robust start
        retry_cfg = replace(base, robust_start="on", scale=replace(base.scale, calibration=False))
    elif res.start.get("applied"):  # the start was moved: try without the move
        retry_cfg = replace(base, robust_start="off")
    else:
        retry_cfg = replace(base, robust_start="on")
    res2 = refine(seq, body, cues, retry_cfg)
    fig2, fails2 = _judge(seq, before, res2, body, cues, coco_before)
    attempts.append(_attempt("robust", res2, fig2, fails2))
    if not fails2:
        res2.guard = {
            "status": "retried",
            "input": before,
            "attempts": attempts,
            "reason": "default refinement was worse than the input: " + "; ".join(fails),
        }
        res2.wall_time_s = time.perf_counter() - t0
        return res2
    fb = fallback_result(seq, body, cues, config, t0, refine)
    fb.guard = {
        "status": "fallback_init",
        "input": before,
        "attempts": attempts,
        "reason": "refinement could not improve on the input (default: "
        + "; ".join(fails)
        + "; robust: "
        + "; ".join(fails2)
        + "); the input is returned unchanged",
    }
    fb.sequence = fb.sequence.replace(meta={**fb.sequence.meta, "guard_status": "fallback_init"})
    return fb


def _mark_uncertain(guard: dict) -> None:
    """Status "uncertain" (and why) where the post-solve checks' two runs disagree and the input could not judge
    them (:mod:`.guard_uncertain`); the result is the same."""
    from .guard_uncertain import UNCERTAIN_GAP, uncertain_reason

    why = uncertain_reason(guard, gap=UNCERTAIN_GAP)
    if why:
        guard.update(status="uncertain", reason=why)


def _mark_path_move(guard: dict, body, seq: MotionSequence, res) -> None:
    """Status "uncertain" (and why) on a short moving clip (:func:`short_moving`) still "ok" whose refined root path
    left the input's where the planted feet do not back the move (:mod:`.guard_path`: one run suffices, so clips no
    post-solve check solves twice are judged too); its figures go into ``guard["path_check"]``. The result is the
    same."""
    from .guard_path import path_move_check

    if guard.get("status") != "ok" or not short_moving(seq):
        return
    why, info = path_move_check(body, seq, res.sequence)
    guard["path_check"] = info
    if why:
        guard.update(status="uncertain", reason=why)


def guard_result(seq: MotionSequence, body, cues, res, config=None, *, refine):
    """Judge an already computed result (``refine --stream``): keep it, or fall back to the input.

    ``refine`` is :func:`htd_refine.optim.refine.refine` (it makes the fallback; passed in, see
    :func:`fallback_result`).

    No retry (a stream cannot be re-run); ``res.guard`` is set, and a fallback replaces ``res``.
    """
    t0 = time.perf_counter()
    before, coco_before = _figures(seq, body, cues)
    fig, fails = _judge(seq, before, res, body, cues, coco_before)
    attempts = [_attempt("stream", res, fig, fails)]
    if not fails:
        res.guard = {"status": "ok", "input": before, "attempts": attempts}
        return res
    from .config import RefineConfig

    fb = fallback_result(seq, body, cues, config or RefineConfig(progress=False), t0, refine)
    fb.guard = {
        "status": "fallback_init",
        "input": before,
        "attempts": attempts,
        "reason": "refinement could not improve on the input ("
        + "; ".join(fails)
        + "); the input is returned unchanged",
    }
    return fb


def warning_line(guard: Optional[dict], what: str = "") -> Optional[str]:
    """One ``warning:`` line for a status other than "ok" (None for "ok" or no guard)."""
    if not guard or guard.get("status", "ok") == "ok":
        return None
    st = guard["status"]
    head = f"warning: {what}: " if what else "warning: "
    if st == "retried":
        return head + f"refinement retried with the robust start ({guard.get('reason', '')})"
    if st == "uncertain":
        return head + f"the input could not judge the refinement (guard status uncertain; written as refined): " \
            f"{guard.get('reason', '')}"
    return head + f"refinement fell back to the input (guard status {st}): {guard.get('reason', '')}"
