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

from ..conventions import camera_centres, project, world_to_camera
from ..sequence import MotionSequence
from .robust_start import START_GATE, keypoint_misfit

MODES = ("layout", "camera")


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


def affine_camera_joints(
    joints_world: torch.Tensor,
    pelvis_world: torch.Tensor,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    mode: str = "layout",
) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, b) with camera-space joints ``J_c(s) = a + s b`` (T,J,3) after rescaling by s."""
    if mode not in MODES:
        raise ValueError(f"scale mode must be one of {MODES}, got {mode!r}")
    C = camera_centres(R_w2c, t_w2c)
    if mode == "layout":
        a = torch.einsum("tij,tnj->tni", R_w2c, joints_world - pelvis_world[:, None])
        b = torch.einsum("tij,tj->ti", R_w2c, pelvis_world - C)[:, None].expand_as(a)
    else:
        a = (
            world_to_camera(joints_world, R_w2c, R_w2c.new_zeros(t_w2c.shape))
            - torch.einsum("tij,j->ti", R_w2c, C[0])[:, None]
        )
        b = -torch.einsum("tij,tj->ti", R_w2c, C - C[0])[:, None].expand_as(a)
    return a, b


def _box(x: torch.Tensor, h: int) -> torch.Tensor:
    """Moving average over 2h+1 frames along dim 0, valid part only (T−2h frames)."""
    if h <= 0:
        return x
    c = torch.cumsum(torch.cat((x.new_zeros(1, *x.shape[1:]), x)), 0)
    return (c[2 * h + 1 :] - c[: -2 * h - 1]) / (2 * h + 1)


def _velocity_terms(
    joints_world, pelvis_world, R_w2c, t_w2c, vel_hat, fps, vel_conf, mode, window_s, centroid, smooth_s
):
    """Windowed displacements of the velocity estimate: ``(d_hat_vec, a_d, b_d, weight, n)`` or a reason (str).

    The cost of a scale s is ``Σ weight ‖a_d + s b_d − d_hat_vec‖²`` (:func:`velocity_cost`).
    """
    f64 = dict(dtype=torch.float64, device="cpu")
    Jw, p = joints_world.detach().to(**f64), pelvis_world.detach().to(**f64)
    R, t = R_w2c.detach().to(**f64), t_w2c.detach().to(**f64)
    V = vel_hat.detach().to(**f64).clone()
    V[0] = 0.0
    T = Jw.shape[0]
    w = int(max(1, min(round(window_s * fps), (T - 1) // 2)))
    if T < 3:
        return "too few frames"
    a, b = affine_camera_joints(Jw, p, R, t, mode)
    if centroid:
        # The body centroid carries the root motion that s scales; averaging the joints
        # cancels most of the initial pose jitter, which would otherwise inflate the
        # induced speeds (|D + noise| is biased upwards) and bias s low.
        a, b, V = a.mean(1, keepdim=True), b.mean(1, keepdim=True), V.mean(1, keepdim=True)
        if vel_conf is not None:
            vel_conf = vel_conf.mean(1, keepdim=True)
    # Windowed displacements: D^t = J_c^t − J_c^{t−w} (each in its own camera), t = w..T−1,
    # and the same from the predicted velocities, Σ_{k=t−w+1..t} V̂^k / fps.
    S = torch.cumsum(V / fps, dim=0)
    # Endpoints are averaged over ±h frames (the same linear filter on both sides keeps
    # exact cues exact), which divides the initial jitter in a and b by √(2h+1).
    h = int(max(0, min(round(smooth_s * fps), (T - 1 - w) // 2 - 1)))
    S, a, b = _box(S, h), _box(a, h), _box(b, h)
    d_hat_vec = S[w:] - S[:-w]  # (T−w−2h, J, 3)
    a_d, b_d = a[w:] - a[:-w], b[w:] - b[:-w]
    if vel_conf is None:
        weight = torch.ones_like(d_hat_vec[..., 0])
    else:
        c = vel_conf.detach().to(**f64).clone()
        c[0] = 0.0
        c = torch.nan_to_num(c)
        Sc = _box(torch.cumsum(c, 0), h)
        weight = (Sc[w:] - Sc[:-w]) / w
    d_hat_vec = torch.nan_to_num(d_hat_vec)
    n = int((weight > 0).sum())
    if n == 0:
        return "no confident velocity cues"
    return d_hat_vec, a_d, b_d, weight, n


def velocity_cost(terms, s: float) -> float:
    """Velocity residual (m²) of scale s, in the estimator's regression form (terms of :func:`_velocity_terms`).

    ``Σ w ‖b_d − (D̂ − a_d)/s‖² / Σ w``: the predicted root displacement brought back to the init's
    scale against the init's own. Its minimiser is the velocity estimate of :func:`estimate_scale`;
    the forward form ``‖a_d + s b_d − D̂‖²`` is biased towards small s by the init's jitter (it rose
    by 37 % at the right scale on a simulated ×0.8 SLAM layout).
    """
    d_hat_vec, a_d, b_d, weight, _ = terms
    return float((weight[..., None] * (b_d - (d_hat_vec - a_d) / s).square()).sum() / weight.sum().clamp_min(1e-12))


def reprojection_px(
    joints_world,
    pelvis_world,
    R_w2c,
    t_w2c,
    K,
    kp2d,
    kp2d_conf,
    s: float = 1.0,
    mode: str = "layout",
    min_conf: float = 0.3,
) -> float:
    """Median over frames of the confidence-weighted mean pixel distance to the keypoints after a rescale by s,
    each frame's 2D centroid offset removed.

    A layout rescale keeps every pelvis on its camera ray and changes the projected *size*; what it can
    fix is therefore measured about the centroids (a camera-space offset of the whole body, which no
    scale fixes, is the robust start's, :mod:`.robust_start`). Camera-space joints after the rescale
    are ``a + s b`` (:func:`affine_camera_joints`); frames with a joint less than 0.1 m deep are
    skipped. NaN without a usable frame.
    """
    f64 = dict(dtype=torch.float64, device="cpu")
    a, b = affine_camera_joints(
        joints_world.detach().to(**f64),
        pelvis_world.detach().to(**f64),
        R_w2c.detach().to(**f64),
        t_w2c.detach().to(**f64),
        mode,
    )
    Jc = (a + s * b).numpy()
    Km = np.asarray(K.detach().cpu().double().numpy() if torch.is_tensor(K) else K, np.float64)
    Km = np.broadcast_to(Km, (Jc.shape[0], 3, 3)) if Km.ndim == 2 else Km
    kp = np.asarray(kp2d.detach().cpu().numpy() if torch.is_tensor(kp2d) else kp2d, np.float64)
    conf = (
        np.ones(kp.shape[:2])
        if kp2d_conf is None
        else np.asarray(kp2d_conf.detach().cpu().numpy() if torch.is_tensor(kp2d_conf) else kp2d_conf, np.float64)
    )
    z = Jc[..., 2]
    uv = project(Jc, Km, 0.1, near="unit", full_k=True)
    ok = np.isfinite(kp).all(-1) & np.isfinite(conf) & (conf >= min_conf)
    w = np.where(ok, np.nan_to_num(conf), 0.0)
    ws = w.sum(1)
    good = (ws > 0) & (z > 0.1).all(1)
    if not good.any():
        return float("nan")
    kp0 = np.nan_to_num(kp)
    cu = (uv * w[..., None]).sum(1) / np.maximum(ws, 1e-9)[:, None]
    ck = (kp0 * w[..., None]).sum(1) / np.maximum(ws, 1e-9)[:, None]
    err = np.linalg.norm((uv - cu[:, None]) - (kp0 - ck[:, None]), axis=-1)
    return float(np.median((err * w).sum(1)[good] / ws[good]))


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
) -> ScaleResult:
    """Scale s that matches induced to predicted camera-space speeds (see the module docstring).

    kp2d (T,17,2) px, kp2d_conf (T,17), K (T,3,3) px: with them (layout mode) the keypoint-size
    estimate (:func:`scale_from_keypoint_size`) decides; without them the velocity estimate does.

    joints_world (T,J,3) m and pelvis_world (T,3) m of the initial motion; vel_hat (T,J,3) m/s
    with frame 0 ignored; vel_conf (T,J) or None. ``min_gain``: keep s = 1 unless the best s
    lowers the cost by at least this fraction; ``deadband``: keep s = 1 when |log s| is below it.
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


def _spread(uv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-frame weighted mean distance (px) of points (T,N,2) from their weighted centroid."""
    ws = w.sum(1).clip(1e-9)
    c = (uv * w[..., None]).sum(1) / ws[:, None]
    return (np.linalg.norm(uv - c[:, None], axis=-1) * w).sum(1) / ws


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
    Jc = world_to_camera(Jw, R, t)
    z = Jc[..., 2]
    ok = np.isfinite(kp).all(-1) & np.isfinite(conf) & (conf >= min_conf) & (z > 0.1)
    uv = project(Jc, Km, 0.1, near="unit", full_k=True)
    w = np.where(ok, np.nan_to_num(conf), 0.0)
    good = ok.sum(1) >= min_points
    res = ScaleResult(mode="layout", method="keypoint size", samples=int(good.sum()))
    if good.sum() < max(3, parts):
        res.reason = "too few frames with confident keypoints"
        return res
    kp0 = np.where(ok[..., None], kp, 0.0)
    r = _spread(uv[good], w[good]) / _spread(kp0[good], w[good]).clip(1e-6)
    r = r[np.isfinite(r) & (r > 0)]
    if r.size < max(3, parts):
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


#: Guard of the keypoint-size scale (:func:`guard_keypoint_scale`): clips shorter than this (s)
#: are not calibrated; shorter than ``SCALE_LONG_CLIP_S`` they need a larger scale and no contrary velocity cue.
SCALE_MIN_CLIP_S = 1.5
SCALE_LONG_CLIP_S = 4.0


def _np64(x) -> np.ndarray:
    return x.detach().cpu().double().numpy() if torch.is_tensor(x) else np.asarray(x, np.float64)


def _velocity_check(
    terms, s: float, long_clip: bool, max_vel_loss: float, ev: dict, fails: list, off_centre: Optional[tuple] = None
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
    static_camera_m: float = 0.05,
    offset_gate: Optional[float] = None,
    min_vel_gain_off_centre: float = 0.5,
    off_centre_check: bool = False,
) -> ScaleResult:
    """Accept a keypoint-size scale only on evidence that it cannot make a given camera worse.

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
      closed form of :func:`estimate_scale`) may not call the layout metric (within 5 %) where keypoint
      size asks for 15 % or more; on shorter clips (where the velocity residual is noise: a true ×0.55
      raised it 4×) the velocity estimate must not point the other way (s < 1 vs > 1).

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

    Otherwise s = 1 and ``reason`` says which test failed; ``evidence`` records every figure.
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
        )
    res.evidence = ev
    if fails:
        res.reason = "declined: " + "; ".join(fails)
        res.scale = 1.0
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
