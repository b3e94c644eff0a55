"""The guard of the keypoint-size layout scale (:func:`guard_keypoint_scale`, called by
:func:`~htd_refine.optim.scale.estimate_scale`): a candidate scale is kept only on evidence that it cannot
make a given camera worse.

Keypoint size alone cannot tell a layout with the wrong metric scale (which rescaling fixes)
from a body whose camera-space depth is off while the camera is right (which rescaling the
layout would break: a ×1.75 was applied to an exact hand-held camera on 35 frames, WA-MPJPE
78 → 183 mm). A constant depth error leaves the camera-space *velocities* as they are, a layout
scale scales them, so the velocity cue tells the two apart. The candidate s is kept only if

* the clip lasts at least ``min_clip_s`` seconds;
* it lowers the reprojection error against the keypoints about their centroids (:func:`reprojection_px`,
  median over frames) by ``min_reproj_gain``;
* on a moving camera's clips shorter than ``long_clip_s``, |log s| exceeds ``short_deadband`` (7 %, as
  the keypoint-size dead band: 15 % declined true SLAM scales of ×0.86 and ×1.17 and doubled WA-MPJPE);
* for a camera that moves (its centre travels ``static_camera_m`` or more; about a tripod a layout
  rescale moves only the body along its rays, which is what keypoint size measures), on clips of
  ``long_clip_s`` or more, the velocity cue must not contradict it: its residual (:func:`velocity_cost`)
  may not rise by more than ``max_vel_loss`` (15 %; a 1 m depth offset under an exact camera raised
  it 35 %, true SLAM scales under GVHMR-like inits by up to 11 %), and the velocity estimate of s (the
  closed form of :func:`.scale.estimate_scale`) may not call the layout metric (within 5 %) where keypoint
  size asks for 15 % or more; on shorter clips (where the velocity residual is noise: a true ×0.55
  raised it 4×) the velocity estimate must not point the other way (s < 1 vs > 1), and a scale that keypoint
  size and image motion agreed on (:mod:`.scale_motion`) is declined where the velocity estimate calls the
  layout metric (within ``AGREED_METRIC_VEL`` = 5 %, the long-clip rule's threshold): both image cues read a
  GVHMR-like init's own depth error as a scale (×1.22–1.30 on metric layouts, RTE ×1.55–2.29 on stress seeds
  0 and 1), which leaves the camera-space velocities as they are, while a layout scale scales them.

* with ``off_centre_check`` (off by default: on the held-out stress seed it made the worst clip worse,
  WA-MPJPE ratio 1.37 -> 1.76, by declining a true SLAM scale; docs/benchmark.md), on a moving
  camera's clips shorter than ``long_clip_s`` whose init is off its keypoints (median
  2D-centroid error above ``offset_gate``, default the robust start's gate
  :data:`~htd_refine.optim.robust_start.START_GATE`, × the keypoint box height), the velocity
  residual must fall by ``min_vel_gain_off_centre`` (50 %) at s. A layout scale about the first
  camera moves the body along its rays and leaves its 2D centroid where it was, and scales the
  camera-space velocities; an init off its keypoints has a camera-space offset, whose depth part
  alone makes the body look too near or too far and leaves the velocities as they are. In the
  stress benchmark (45 frames, 0.3–1.5 m offsets, SLAM ×0.5–2; seeds 0 and 1) keypoint size
  asked for ×0.76–1.47 under exact cameras, where the residual at the candidate was 0.51–10.6×
  that at 1 but for one clip, and the rescaled layouts broke WA-MPJPE / RTE of 8 clips, while
  15 of 25 SLAM layouts lowered it by 56–94 % (the others are declined). About a tripod the
  rescale is what keypoint size measures (the body moved along its rays) and is kept.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

import numpy as np
import torch

from ..conventions import camera_centres, world_to_camera
from .robust_start import START_GATE, keypoint_misfit
from .scale_check import AGREED_METHOD
from .scale_cues import reprojection_px, velocity_cost

if TYPE_CHECKING:
    from .scale import ScaleResult

#: Guard of the keypoint-size scale (:func:`guard_keypoint_scale`): clips shorter than this (s)
#: are not calibrated; shorter than ``SCALE_LONG_CLIP_S`` they need a larger scale and no contrary velocity cue.
SCALE_MIN_CLIP_S = 1.5
SCALE_LONG_CLIP_S = 4.0
#: a short clip's scale that keypoint size and image motion agreed on is declined on a moving camera when the
#: velocity estimate is within this (log) of 1: the velocity cue calls the layout metric (the long-clip rule's 5 %)
AGREED_METRIC_VEL = 0.05
#: m: a camera whose centre travels less than this is static for the scale's tests (``static_camera_m``)
STATIC_CAMERA_M = 0.05


def camera_travel_m(R_w2c, t_w2c) -> float:
    """m: the farthest the camera centre gets from its first position (float64; what ``STATIC_CAMERA_M`` is
    compared with)."""
    C = camera_centres(np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64))
    return float(np.linalg.norm(C - C[:1], axis=-1).max())


def _np64(x) -> np.ndarray:
    return x.detach().cpu().double().numpy() if torch.is_tensor(x) else np.asarray(x, np.float64)


def _velocity_check(
    terms, s: float, long_clip: bool, max_vel_loss: float, ev: dict, fails: list, off_centre: Optional[tuple] = None,
    agreed: bool = False,
) -> None:
    """The velocity test of :func:`guard_keypoint_scale` for a moving camera: records its figures in ``ev``
    and appends a reason to ``fails`` where the velocity cue contradicts the keypoint-size scale ``s``.
    ``off_centre``: ``(misfit, gate, min_gain, long_clip_s)`` for a short clip's init off its keypoints,
    whose scale the velocity residual must confirm by falling ``min_gain``."""
    c1, cs = velocity_cost(terms, 1.0), velocity_cost(terms, s)
    gain = 1.0 - cs / c1 if c1 > 0 else 0.0
    d_hat_vec, a_d, b_d, weight, _ = terms
    wr = weight[..., None] * (d_hat_vec - a_d)
    num, den = float((wr * (d_hat_vec - a_d)).sum()), float((wr * b_d).sum())
    sv = num / den if num > 0 and den > 0 else float("nan")
    if not 0.25 < sv < 4.0:  # a root that hardly moves in camera space: the estimate says nothing
        sv = float("nan")
    ev.update(velocity_cost_at_1=c1, velocity_cost_at_scale=cs, velocity_gain=gain, velocity_scale=sv)
    if long_clip:
        # The velocity estimate is biased by the init's own speed errors (a GVHMR-like init's
        # lag and speed error put it 0.2-0.45 in log scale off true SLAM scales), so only a clear
        # contradiction declines: the residual rising by more than ``max_vel_loss``, or the
        # velocity estimate saying "metric" (within 5 %) while keypoint size asks for 15 % or more.
        if gain < -max_vel_loss:
            ev["velocity_contradicts"] = True
            fails.append(f"the velocity cue contradicts it (residual {c1:.4g} -> {cs:.4g} m^2, {-gain:.1%} worse)")
        elif np.isfinite(sv) and abs(np.log(sv)) < 0.05 and abs(np.log(s)) > 0.15:
            ev["velocity_contradicts"] = True
            fails.append(f"the velocity cue finds the layout metric ({sv:.3f}) where keypoint size asks for {s:.3f}")
    elif off_centre is not None and gain < off_centre[2]:
        # off its keypoints: the size mismatch may be the offset's depth, which leaves the camera-space
        # velocities as they are; only a layout scale that the velocity cue clearly confirms is kept
        off, gate, min_gain, long_clip_s = off_centre
        fails.append(
            f"the init is off its keypoints (2D centroid {off:.0%} of the box height > {gate:.0%}) and "
            f"the velocity cue does not confirm the scale (residual {gain:+.0%} < {min_gain:+.0%}): on a "
            f"clip under {long_clip_s:g} s its size mismatch may be a camera-space offset's depth"
        )
    elif agreed and np.isfinite(sv) and abs(np.log(sv)) < AGREED_METRIC_VEL:
        # keypoint size and image motion both read the init's own depth error as a scale (a GVHMR-like init
        # projected ×1.22-1.30 small on a metric layout); a layout scale would scale the camera-space
        # velocities too, and the velocity cue finds them metric
        ev["velocity_contradicts"] = True
        fails.append(f"the velocity cue finds the layout metric ({sv:.3f}) where keypoint size and image motion "
                     f"ask for {s:.3f}")
    elif np.isfinite(sv) and abs(np.log(sv)) > 0.15 and np.sign(np.log(sv)) != np.sign(np.log(s)):
        # on a short clip the velocity residual is noise (7 windows of 45 frames), its estimate's
        # direction still says something: a layout too large for one cue and too small for the other
        fails.append(f"keypoint size ({s:.3f}) and velocity ({sv:.3f}) point opposite ways")


def guard_keypoint_scale(
    res: ScaleResult,
    terms,
    joints_world,
    pelvis_world,
    R_w2c,
    t_w2c,
    K,
    kp2d,
    kp2d_conf,
    fps: float,
    window_s: float = 1.0,
    bounds=(0.5, 2.0),
    min_clip_s: float = SCALE_MIN_CLIP_S,
    long_clip_s: float = SCALE_LONG_CLIP_S,
    min_reproj_gain: float = 0.02,
    short_deadband: float = 0.07,
    max_vel_loss: float = 0.15,
    static_camera_m: float = STATIC_CAMERA_M,
    offset_gate: Optional[float] = None,
    min_vel_gain_off_centre: float = 0.5,
    off_centre_check: bool = False,
) -> ScaleResult:
    """Accept a keypoint-size scale only on evidence that it cannot make a given camera worse.

    The candidate s is kept only if it passes every test of the module docstring (the parameters
    name their thresholds); otherwise s = 1 and ``reason`` says which test failed; ``evidence`` records
    every figure.
    """
    T = int(joints_world.shape[0])
    s = float(res.scale)
    ev = dict(res.evidence)
    ev.update(candidate=s, frames=T, seconds=T / float(fps))
    rep1 = reprojection_px(joints_world, pelvis_world, R_w2c, t_w2c, K, kp2d, kp2d_conf, 1.0)
    reps = reprojection_px(joints_world, pelvis_world, R_w2c, t_w2c, K, kp2d, kp2d_conf, s)
    ev.update(reprojection_px_at_1=rep1, reprojection_px_at_scale=reps)
    fails = []
    if T / float(fps) < min_clip_s:
        fails.append(f"clip too short for a scale ({T} frames < {min_clip_s:g} s)")
    if not (np.isfinite(rep1) and np.isfinite(reps) and reps < (1.0 - min_reproj_gain) * rep1):
        fails.append(f"does not lower the reprojection error ({rep1:.1f} -> {reps:.1f} px)")
    C = camera_centres(R_w2c.detach().cpu().double(), t_w2c.detach().cpu().double())
    travel = float((C - C[:1]).norm(dim=-1).max())
    ev["camera_travel_m"] = travel
    long_clip = T / float(fps) >= long_clip_s
    off_centre, off, gate = False, 0.0, START_GATE if offset_gate is None else float(offset_gate)
    if off_centre_check and not long_clip and kp2d is not None:
        Jc = world_to_camera(_np64(joints_world), _np64(R_w2c), _np64(t_w2c))
        kp = _np64(kp2d)
        cf = np.ones(kp.shape[:2]) if kp2d_conf is None else _np64(kp2d_conf)
        c0, h, good = keypoint_misfit(Jc, _np64(K), kp, cf, centroid=True)
        off = float(np.nanmedian(c0)) / max(float(np.nanmedian(h)), 1e-9) if good.any() else 0.0
        ev["centroid_misfit_rel"] = off
        off_centre = off > gate
    if not long_clip and travel >= static_camera_m and abs(np.log(s)) < short_deadband:
        fails.append(f"within the ±{short_deadband:.0%} dead band of a moving camera's clip under {long_clip_s:g} s")
    if travel < static_camera_m:
        # A tripod: rescaling the layout about it moves no camera, only the body along its rays,
        # which is what the keypoint size measures; the given camera cannot be made worse.
        ev["velocity_check"] = "not needed (static camera)"
    elif isinstance(terms, str):
        fails.append(f"no velocity evidence ({terms})")
    else:
        _velocity_check(
            terms,
            s,
            long_clip,
            max_vel_loss,
            ev,
            fails,
            (off, gate, min_vel_gain_off_centre, long_clip_s) if off_centre else None,
            agreed=res.method == AGREED_METHOD,
        )
    res.evidence = ev
    if fails:
        res.reason = "declined: " + "; ".join(fails)
        res.scale = 1.0
    return res
