"""E_reg's target low-passed (issue 21, round 11; a benchmark-only knob, ``ContactTrials.reg_target_sigma``).

The paper's E_reg pulls θ, Γ, τ toward the initialization with λ_reg = 1e4 at every frequency, so the init's
per-frame error passes into the solve wherever no cue outvotes it (round 10, ``benchmarks/feet_pops_source.py``:
with the init exact the solve's pops fall 81–94 %; the leg angles, which no cue but the ankles' sees, carry most
of it). Here the *target* of E_reg is a zero-phase Gaussian low-pass of the init (σ in frames), while the solve
still starts from the init itself: the regulariser then holds the init's slow motion and no longer its jitter.

* τ (m) is filtered linearly;
* θ and Γ (axis-angle, rad) as unit quaternions made sign-continuous over time (the hemisphere fix), filtered
  component-wise and renormalised (the chordal mean of nearby rotations), then written back as the axis-angle
  vector nearest the init's own (``a`` or ``a ± 2π`` along the same axis), because E_reg compares axis-angle
  coordinates and a wrap near π must not look like a 2π jump.

Same shapes, dtype and device as the init; the solver's band structure and cost are unchanged (only the centre of
the prior moves).
"""
from __future__ import annotations

import math

import numpy as np
import torch

from ..core.gauss import gaussian_filter1d_nearest

#: the parameters E_reg pulls to the init (:func:`.energy.energy_reg`), and which are rotations
PARAMS = ("body_pose", "global_orient", "transl")
ROTATIONS = ("body_pose", "global_orient")
#: body_pose joints (SMPL joint − 1) of the legs: hips 1/2, knees 4/5, ankles 7/8, feet 10/11 (``reg_adapt="legs"``:
#: round 10 found the TRAM-like pops carried by these angles, −49–50 % with the GT's)
LEG_JOINTS = (0, 1, 3, 4, 6, 7, 9, 10)
#: the angles the COCO-17 cues observe one by one (``reg_adapt="limbs"``): hips 1/2 and knees 4/5 (they move the
#: knee and ankle keypoints), shoulders 16/17 and elbows 18/19 (elbows, wrists). Not the spine, neck and collars (a
#: chain of five joints under the two shoulder points) nor the ankles and feet (no toe or heel keypoint): round 11's
#: ``reg_adapt`` raised the acceleration error most on those
LIMB_JOINTS = (0, 1, 3, 4, 15, 16, 17, 18)


def lowpass_target(init: dict, sigma: float) -> dict:
    """``init`` (``body_pose (T,D)``, ``global_orient (T,3)``, ``transl (T,3)``, torch) with each low-passed by a
    Gaussian of ``sigma`` frames (edges: nearest); other keys are kept as they are. ``sigma <= 0``: ``init``."""
    if sigma is None or float(sigma) <= 0:
        return init
    out = dict(init)
    for name in PARAMS:
        x = init[name]
        a = x.detach().cpu().numpy().astype(np.float64)
        if name in ROTATIONS:
            T = a.shape[0]
            y = smooth_rotvecs(a.reshape(T, -1, 3), float(sigma)).reshape(a.shape)
        else:
            y = gaussian_filter1d_nearest(a, float(sigma), axis=0)
        out[name] = torch.as_tensor(y, dtype=x.dtype, device=x.device)
    return out


def smooth_rotvecs(rv: np.ndarray, sigma: float) -> np.ndarray:
    """Axis-angle (T,J,3) low-passed on sign-continuous quaternions, returned nearest the input's own vectors."""
    q = _quat(rv)
    d = (q[1:] * q[:-1]).sum(-1)  # (T-1,J): a negative dot is the same rotation on the other hemisphere
    sign = np.concatenate([np.ones_like(d[:1]), np.cumprod(np.where(d < 0, -1.0, 1.0), axis=0)])
    q = q * sign[..., None]
    q = gaussian_filter1d_nearest(q, sigma, axis=0)
    return _nearest_rotvec(q, rv)


def _quat(rv: np.ndarray) -> np.ndarray:
    """(…,3) axis-angle → (…,4) quaternions (w, x, y, z)."""
    a = np.linalg.norm(rv, axis=-1, keepdims=True)
    half = 0.5 * a
    s = np.where(a > 1e-8, np.sin(half) / np.maximum(a, 1e-12), 0.5 - a * a / 48.0)
    return np.concatenate([np.cos(half), rv * s], axis=-1)


def _nearest_rotvec(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(…,4) quaternions (any norm) → (…,3) axis-angle, of the vectors ``axis·(a + 2πk)``, k ∈ {−1, 0, 1}, the
    one nearest ``ref`` (…,3)."""
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
    q = np.where(q[..., :1] < 0, -q, q)  # w ≥ 0: angle in [0, π]
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    a = 2.0 * np.arctan2(n, q[..., :1])
    axis = np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)
    best = axis * a
    dist = np.linalg.norm(best - ref, axis=-1, keepdims=True)
    for k in (-1.0, 1.0):
        cand = axis * (a + 2.0 * math.pi * k)
        dk = np.linalg.norm(cand - ref, axis=-1, keepdims=True)
        better = dk < dist
        best, dist = np.where(better, cand, best), np.where(better, dk, dist)
    return best


def reg_scale(prob, x: torch.Tensor) -> tuple[float, dict]:
    """(factor on λ_reg, info) of round 11's second trial (``ContactTrials.reg_adapt``): the acceleration cue's
    jerk power over the init's own, at most 1.

    Both are camera-space COCO-17 joint accelerations differenced once (``A^{t+1} − A^t``, (m/s²)², the cue's
    confidences weighting both): a white error of the init shows as jerk power far above the cue's, a smooth
    (over-smoothed) init shows less. E_reg is then the init's likelihood with its variance scaled by the excess
    (inverse-variance weighting): a noisy init is pulled less, a smooth or exact one (ratio ≥ 1) exactly as the
    paper's. No cue: 1."""
    from ..conventions import acceleration, world_to_camera
    from .body_halves import body_forward

    cues = prob.cues
    if cues.acc is None:
        return 1.0, {"why": "no acceleration cue"}
    p = prob.split(x)
    o = body_forward(prob.body, p["global_orient"], p["body_pose"], p["transl"], prob.betas)
    a = acceleration(world_to_camera(o.coco17, prob.R_w2c, prob.t_eff(x)), prob.fps)  # (T−2,17,3), frames 1..T−2
    ah = cues.acc[1:-1].to(a.dtype)
    c = torch.ones(ah.shape[:-1], dtype=a.dtype) if cues.acc_conf is None else cues.acc_conf[1:-1].to(a.dtype)
    w = torch.minimum(c[1:], c[:-1])
    if a.shape[0] < 2 or float(w.sum()) <= 0:
        return 1.0, {"why": "too few frames"}
    p_init = float((w * (a[1:] - a[:-1]).square().sum(-1)).sum() / w.sum())
    p_cue = float((w * (ah[1:] - ah[:-1]).square().sum(-1)).sum() / w.sum())
    scale = 1.0 if p_init <= 0 else min(1.0, p_cue / p_init)
    return scale, {"p_init": p_init, "p_cue": p_cue, "scale": scale}
