"""Scale calibration before refinement (paper Sec. 3.3, "Input and Pre-Processing").

Monocular pipelines get the metric scale of the world layout (camera trajectory, and the
human root path composed with it) from depth networks or body-size priors, and the two may
disagree. The body itself (bone lengths, from the HMR's shape) is taken as right. We pick
one scale ``s`` so that the camera-space joint speeds induced by the initial motion match
the speeds PVA-Net predicts.

What is rescaled (``mode``):

* ``"layout"`` (default): the world translations of **both** the camera centres ``C^t`` and
  the pelvis ``p^t`` about the first camera centre ``C^0``: ``C' = C^0 + s (C − C^0)``,
  ``p' = C^0 + s (p − C^0)``. Rotations and the pose are unchanged, so every frame's
  camera-to-pelvis vector is scaled by s (depth and root motion), the limbs are not. This is
  the error of a reconstruction whose whole layout has the wrong metric scale (TRAM's
  depth-scaled SLAM trajectory composed with the human, a wrong focal length).
* ``"camera"``: only the camera centres (the human world motion is taken as metric, the
  camera trajectory came from a separately scaled SLAM).

In both modes the camera-space joints are affine in s: ``J_c(s) = a + s b``. The estimator,
chosen to be robust to the jitter of the initial motion (which inflates its speeds):

* the COCO-17 joints are averaged to the body centroid (the root motion is what s scales;
  averaging cancels most pose jitter);
* speeds are compared on displacements over a window (``window_s`` = 1 s): the predicted
  displacement ``Σ V̂^k / fps`` over the window against ``J_c^t − J_c^{t−w}`` of the init
  (each frame in its own camera, so the sum telescopes exactly);
* both sides are averaged over ±``smooth_s`` = 0.25 s at the window ends (the same linear
  filter on both keeps exact cues exact);
* ``s`` comes from the vector least squares between the initial root displacements ``b_d``
  and the predicted ones ``D̂ − a_d``, in closed form (w = the velocity confidences), as the
  regression ``b_d ≈ (1/s)(D̂ − a_d)``: the initial motion is the noisy side, so it is the
  dependent variable. The paper matches *magnitudes*; we measured that magnitudes, and the
  regression the other way round, are biased towards small s by the initial jitter and
  depth errors (0.36–0.78 on simulated TRAM-like tracking shots whose true scale was 1);
* the estimate is accepted only if it is stable: the estimates of ``parts`` = 4 consecutive
  pieces of the clip span at most ``max_part_disagreement`` = 0.1 in log scale (a camera that
  tracks its subject leaves little camera-space root motion, and slowly varying HMR depth errors
  make the estimate wander). With two halves and 5 %, 2 of 20 simulated TRAM-like walks (true
  scale 1) still got 0.83 and 1.05, and the 0.83 raised WA-MPJPE from 92 to 158 mm.

**Keypoint size first** (layout mode, when the 2D keypoints and intrinsics are passed): a layout
scaled by s puts the body s times too far from the camera while its limbs keep their metric
length, so the body projects 1/s times too small against the detected keypoints. Per frame,
``r = spread(projected init) / spread(keypoints)`` (mean pixel distance of the confident
keypoints from their centroid) is the factor to apply; s is the median over frames, accepted
when the medians of the ``parts`` pieces of the clip agree within ``max_part_disagreement`` and
|log s| exceeds ``kp_deadband`` = 7 % (HMR depth biases of a few per cent, which a layout rescale
would wrongly push into an accurate camera path, stay below it). Measured on simulated
hand-held walks (TRAM-like init, SLAM layout scaled by 0.8 / 1.0 / 1.25, 4 seeds, 150 frames):
keypoint size gave 1.24–1.29 / 0.99–1.03 / 0.79–0.82 for targets 1.25 / 1 / 0.8, the velocity
estimate 1.28–1.85 / 1.02–1.48 / 0.82–1.18 (a camera that tracks its subject leaves little
camera-space root motion), and the velocity estimate was rejected as unstable in every case.
The velocity estimate below is the fallback when there are no keypoints (or in camera mode).

s stays 1 (with the reason recorded) when it is not stable, without velocity cues, when the cost does
not depend on s (static camera and
static person), or when |log s| < ``deadband`` = 2 %: with 1.5 cm of per-frame root jitter
on a tracking shot the estimate scatters by about 0.5 %, and a needless rescale about the
first camera moves frames 5 m away by centimetres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np
import torch

from ..conventions import camera_centres, world_to_camera
from ..sequence import MotionSequence
from .scale_cues import MODES, _velocity_terms
from .scale_cues import affine_camera_joints as affine_camera_joints  # re-exported: the scale's model and cues
from .scale_cues import reprojection_px as reprojection_px
from .scale_cues import velocity_cost as velocity_cost
from .scale_guard import SCALE_LONG_CLIP_S as SCALE_LONG_CLIP_S
from .scale_guard import SCALE_MIN_CLIP_S as SCALE_MIN_CLIP_S
from .scale_guard import guard_keypoint_scale
from .scale_spread import keypoint_size_ratios


@dataclass
class ScaleResult:
    """Outcome of :func:`estimate_scale` (``scale`` is what was applied)."""

    scale: float = 1.0
    raw_scale: float = 1.0
    clamped: bool = False
    mode: str = "layout"
    method: str = "velocity"
    samples: int = 0
    cost_at_1: float = float("nan")
    cost_at_scale: float = float("nan")
    reason: str = ""
    #: what the decision was based on (keypoint-size guard: halves, velocity and reprojection
    #: residuals at 1 and at the candidate, the velocity estimate; see :func:`guard_keypoint_scale`)
    evidence: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def _velocity_scale(
    terms,
    mode: str,
    bounds: tuple[float, float],
    min_gain: float,
    deadband: float,
    parts: int,
    max_part_disagreement: float,
) -> ScaleResult:
    """The velocity estimate of :func:`estimate_scale` from :func:`_velocity_terms` (or its reason, a string)."""
    if isinstance(terms, str):
        return ScaleResult(mode=mode, reason=terms)
    d_hat_vec, a_d, b_d, weight, n = terms
    # Vector least squares on displacements, written as the regression of the *initial*
    # root displacement b_d on the predicted one (D̂ − a_d):  b_d ≈ (1/s)(D̂ − a_d).
    # The initial motion is the noisy side (HMR jitter and slowly varying depth errors), so it
    # must be the dependent variable: regressing the other way (min_s ‖a_d + s b_d − D̂‖²)
    # puts that noise into the denominator and biases s towards 0 (errors in variables;
    # measured 0.36–0.78 on simulated tracking shots whose true scale was 1, 0.55 on a
    # Human3R-like init). Magnitude matching, as the paper words it, is biased the same way.
    wsum = weight.sum()
    r = d_hat_vec - a_d
    wr = weight[..., None] * r
    num = float((wr * r).sum())
    den = float((wr * b_d).sum())
    c1 = float((weight[..., None] * (a_d + b_d - d_hat_vec).square()).sum() / wsum)
    if den <= 0 or num <= 0:
        return ScaleResult(
            scale=1.0,
            raw_scale=float("nan"),
            mode=mode,
            samples=n,
            cost_at_1=c1,
            cost_at_scale=c1,
            reason="scale not observable (initial and predicted root motion do not correlate)",
        )
    s_raw = num / den
    # Split check: with little camera-space root motion (a camera that tracks the subject)
    # or slowly varying depth errors, the estimate is dominated by noise and wanders along the
    # clip. Accept s only when every one of ``parts`` consecutive pieces of the clip agrees on
    # it (their log-estimates span at most ``max_part_disagreement``).
    bounds_idx = np.linspace(0, d_hat_vec.shape[0], parts + 1).round().astype(int)
    pieces = []
    for i0, i1 in zip(bounds_idx[:-1], bounds_idx[1:]):
        sl = slice(int(i0), int(i1))
        dh = float((wr[sl] * b_d[sl]).sum())
        pieces.append(float((wr[sl] * r[sl]).sum()) / dh if dh > 0 else float("nan"))
    logs = np.log(np.clip(pieces, 1e-6, None)) if all(np.isfinite(pieces)) else None
    if logs is None or float(logs.max() - logs.min()) > max_part_disagreement:
        return ScaleResult(
            scale=1.0,
            raw_scale=s_raw,
            mode=mode,
            samples=n,
            cost_at_1=c1,
            cost_at_scale=c1,
            reason="unstable estimate: parts of the clip give " + ", ".join(f"{p:.3f}" for p in pieces),
        )
    s_best = float(np.clip(s_raw, *bounds))
    c_best = float((weight[..., None] * (a_d + s_best * b_d - d_hat_vec).square()).sum() / wsum)
    res = ScaleResult(
        scale=s_best, raw_scale=s_raw, clamped=s_best != s_raw, mode=mode, samples=n, cost_at_1=c1, cost_at_scale=c_best
    )
    if not (c1 - c_best > min_gain * max(c1, 1e-12)):
        res.scale, res.cost_at_scale, res.reason = 1.0, c1, "cost does not depend on the scale"
    elif abs(np.log(s_best)) < deadband:
        # Below the estimator's noise floor; rescaling about the first camera would move
        # distant frames by centimetres for no gain.
        res.scale, res.cost_at_scale, res.reason = 1.0, c1, f"within the ±{deadband:.0%} dead band"
    elif res.clamped:
        res.reason = f"optimum at the bound {bounds}"
    return res


def estimate_scale(
    joints_world: torch.Tensor,
    pelvis_world: torch.Tensor,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    vel_hat: torch.Tensor,
    fps: float,
    vel_conf: Optional[torch.Tensor] = None,
    mode: str = "layout",
    window_s: float = 1.0,
    bounds: tuple[float, float] = (0.5, 2.0),
    min_gain: float = 1e-3,
    centroid: bool = True,
    smooth_s: float = 0.25,
    deadband: float = 0.02,
    parts: int = 4,
    max_part_disagreement: float = 0.1,
    kp2d: Optional[torch.Tensor] = None,
    kp2d_conf: Optional[torch.Tensor] = None,
    K: Optional[torch.Tensor] = None,
    kp_deadband: float = 0.07,
    guard: bool = True,
    off_centre_check: bool = False,
    motion: bool = True,
) -> ScaleResult:
    """Scale s that matches induced to predicted camera-space speeds (see the module docstring).

    kp2d (T,17,2) px, kp2d_conf (T,17), K (T,3,3) px: with them (layout mode) the keypoint-size
    estimate (:func:`scale_from_keypoint_size`) decides; without them the velocity estimate does.

    joints_world (T,J,3) m and pelvis_world (T,3) m of the initial motion; vel_hat (T,J,3) m/s
    with frame 0 ignored; vel_conf (T,J) or None. ``min_gain``: keep s = 1 unless the best s
    lowers the cost by at least this fraction; ``deadband``: keep s = 1 when |log s| is below it.
    ``motion`` (with ``guard``): on clips under ``SCALE_LONG_CLIP_S`` a keypoint-size candidate is replaced by
    the scale fitted to the body's image motion where that is determined (:mod:`.scale_motion`).
    """
    if kp2d is not None and K is not None and mode == "layout":
        res = scale_from_keypoint_size(
            joints_world,
            R_w2c,
            t_w2c,
            K,
            kp2d,
            kp2d_conf,
            bounds=bounds,
            deadband=kp_deadband,
            parts=parts,
            max_part_disagreement=max_part_disagreement,
        )
        if guard and motion and joints_world.shape[0] / float(fps) < SCALE_LONG_CLIP_S and res.samples:
            res = _motion_scale(res, joints_world, pelvis_world, R_w2c, t_w2c, K, kp2d, kp2d_conf, bounds, kp_deadband)
            from .scale_motion import conservative_scale

            res = conservative_scale(res, kp_deadband, bounds)
        if res.scale == 1.0 or not guard:
            return res
        terms = _velocity_terms(
            joints_world, pelvis_world, R_w2c, t_w2c, vel_hat, fps, vel_conf, mode, window_s, centroid, smooth_s
        )
        return guard_keypoint_scale(
            res,
            terms,
            joints_world,
            pelvis_world,
            R_w2c,
            t_w2c,
            K,
            kp2d,
            kp2d_conf,
            fps,
            window_s=window_s,
            bounds=bounds,
            off_centre_check=off_centre_check,
        )
    terms = _velocity_terms(
        joints_world, pelvis_world, R_w2c, t_w2c, vel_hat, fps, vel_conf, mode, window_s, centroid, smooth_s
    )
    return _velocity_scale(terms, mode, bounds, min_gain, deadband, parts, max_part_disagreement)


def _motion_scale(res, joints_world, pelvis_world, R_w2c, t_w2c, K, kp2d, kp2d_conf, bounds, deadband):
    """:func:`~htd_refine.optim.scale_motion.motion_scale` on the init's camera-space COCO-17 and pelvis."""
    from .scale_guard import STATIC_CAMERA_M, camera_travel_m
    from .scale_guard import _np64 as np64
    from .scale_motion import motion_scale

    R, t = np64(R_w2c), np64(t_w2c)
    Jc = world_to_camera(np64(joints_world), R, t)
    P = world_to_camera(np64(pelvis_world), R, t)
    conf = None if kp2d_conf is None else np64(kp2d_conf)
    moving = camera_travel_m(R, t) >= STATIC_CAMERA_M  # as the scale guard's
    return motion_scale(res, Jc, P, np64(K), np64(kp2d), conf, bounds=bounds, deadband=deadband, moving=moving)


def scale_from_keypoint_size(
    joints_world: torch.Tensor,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    K: torch.Tensor,
    kp2d,
    kp2d_conf=None,
    bounds: tuple[float, float] = (0.5, 2.0),
    deadband: float = 0.07,
    parts: int = 4,
    max_part_disagreement: float = 0.1,
    min_conf: float = 0.3,
    min_points: int = 8,
) -> ScaleResult:
    """Layout scale from the projected body size against the 2D keypoints (module docstring).

    joints_world (T,17,3) m: COCO-17 of the initial motion; kp2d (T,17,2) px; kp2d_conf (T,17).
    """
    f64 = np.float64
    Jw = joints_world.detach().cpu().double().numpy()
    R, t = R_w2c.detach().cpu().double().numpy(), t_w2c.detach().cpu().double().numpy()
    Km = np.asarray(K.detach().cpu().double().numpy() if torch.is_tensor(K) else K, f64)
    Km = np.broadcast_to(Km, (Jw.shape[0], 3, 3)) if Km.ndim == 2 else Km
    kp = np.asarray(kp2d.detach().cpu().numpy() if torch.is_tensor(kp2d) else kp2d, f64)
    conf = (
        np.ones(kp.shape[:2])
        if kp2d_conf is None
        else np.asarray(kp2d_conf.detach().cpu().numpy() if torch.is_tensor(kp2d_conf) else kp2d_conf, f64)
    )
    r, n_good = keypoint_size_ratios(Jw, R, t, Km, kp, conf, min_conf, min_points)
    res = ScaleResult(mode="layout", method="keypoint size", samples=n_good)
    if n_good < max(3, parts) or r.size < max(3, parts):
        res.reason = "too few frames with confident keypoints"
        return res
    s_raw = float(np.median(r))
    pieces = [float(np.median(p)) for p in np.array_split(r, parts) if p.size]
    res.raw_scale = s_raw
    res.evidence = {
        "keypoint_size_parts": pieces,
        "keypoint_size_halves": [float(np.median(p)) for p in np.array_split(r, 2) if p.size],
    }
    logs = np.log(pieces)
    if float(logs.max() - logs.min()) > max_part_disagreement:
        res.reason = "unstable estimate: parts of the clip give " + ", ".join(f"{p:.3f}" for p in pieces)
        return res
    s_best = float(np.clip(s_raw, *bounds))
    res.clamped = s_best != s_raw
    if abs(np.log(s_best)) < deadband:
        res.reason = f"within the ±{deadband:.0%} dead band of the keypoint-size estimate"
        return res
    res.scale = s_best
    res.reason = f"optimum at the bound {bounds}" if res.clamped else ""
    return res


def apply_scale(seq: MotionSequence, J0: np.ndarray, s: float, mode: str = "layout") -> MotionSequence:
    """Rescale a sequence's world layout by s about the first camera centre (see module docstring).

    J0 (3,) m: rest pelvis of the body in use (``transl`` moves the model origin, the pelvis
    sits at ``transl + J0`` because the root rotation turns about the pelvis).
    """
    if mode not in MODES:
        raise ValueError(f"scale mode must be one of {MODES}, got {mode!r}")
    if s == 1.0:
        return seq
    R = np.asarray(seq.R_w2c, np.float64)
    t = np.asarray(seq.t_w2c, np.float64)
    C = camera_centres(R, t)
    C0 = C[0]
    C_new = C0 + s * (C - C0)
    t_new = -np.einsum("tij,tj->ti", R, C_new)
    changes = {"t_w2c": t_new.astype(seq.t_w2c.dtype)}
    if mode == "layout":
        J0 = np.asarray(J0, np.float64).reshape(3)
        pelvis = np.asarray(seq.transl, np.float64) + J0
        changes["transl"] = (C0 + s * (pelvis - C0) - J0).astype(seq.transl.dtype)
    return seq.replace(**changes)
