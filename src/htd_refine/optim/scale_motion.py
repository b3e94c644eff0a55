"""The layout scale on short clips from where the body moves in the image, not only how large it looks.

Keypoint size (:func:`~htd_refine.optim.scale.scale_from_keypoint_size`) cannot tell a layout with the
wrong metric scale from a camera-space offset of the body: both make it look too near or too far. Over
a clip they differ in how the body *moves* in the image. A layout scaled about the camera puts every
pelvis ``a`` times as far along its own ray (camera-space pelvis ``P' = a P``, limbs metric): its
projected path is unchanged, only its size. A constant camera-space offset ``δ`` (``P' = P + δ``)
shrinks or grows the projected path with its size and shifts it. With the init's camera-space joints
``X = P + L`` (pelvis ``P``, limbs ``L``), :func:`fit_layout_and_offset` finds the ``σ`` and ``δ`` that
bring ``σ P + δ + L`` onto the keypoints, in closed form: per joint the projection meets the
normalised keypoint ``x̂`` when ``(σ P + δ + L)_xy − x̂ (σ P + δ + L)_z = 0``, two equations linear in
``(σ, δ)``, weighted by the confidence / depth² (image errors) and a Geman–McClure kernel (a few
wrong keypoints cannot pull the fit; IRLS). ``σ`` is the layout scale to apply (the meaning of
:func:`~htd_refine.optim.scale.apply_scale`'s ``s``: camera-space pelvis × s), ``δ`` what is left to the
robust start (:mod:`.robust_start`).

σ is determined only when the pelvis moves in camera space relative to its depth (a person walking
past a camera; not a camera that tracks its subject): its standard error ``se`` (from the normal
equations and the residual) says so. In the stress benchmark (45 frames, camera-space offsets of
0.3–1.5 m, SLAM ×0.5–2; ``benchmarks/stress_variants.py``), keypoint size asked for ×2.4–3.5 where the
right layout scale was ×1.6–1.9 (the offset's depth adds) and for ×0.76–1.24 under exact cameras,
where σ gave ×1.4–2.1 and ×0.95–1.19. σ alone is biased on GVHMR-/Human3R-like inits under a moving
camera (their depth errors vary along the clip): over the 216 stress tasks of seeds 0 and 1 the mean
|log| error of the candidate against the right scale (1 or the simulated SLAM scale) was, moving /
static cameras, 0.122 / 0.102 for keypoint size, 0.119 / 0.070 for σ and 0.077 / 0.059 for the rule below
(none: 0.152 / 0.137).

:func:`motion_scale` is how :func:`~htd_refine.optim.scale.estimate_scale` uses it: on clips shorter than
``SCALE_LONG_CLIP_S`` (where the velocity cue, which also tells the two apart, is noise), where σ is
determined, a scale needs both cues to agree: keypoint size ``k`` and σ both beyond the ±7 % dead band on
the same side of 1 give the candidate ``√(k σ)``, anything else gives none; the scale guard
(:mod:`.scale_guard`) then judges it like any candidate, and the post-solve check (:mod:`.scale_check`)
does not second-guess it (the energy prefers the unscaled layout even for true SLAM scales there,
:mod:`.scale_check`). Where σ calls the layout metric and keypoint size does not
(``evidence["motion_metric"]``), the size mismatch is the body's depth, and the robust start removes all of
it (:func:`~htd_refine.optim.robust_start.depth_deadband_for`: no dead band): declining the scale alone
left the depth to the solve, which bent the world path (stress seed 0, TRAM-like static/exact
run_feminine: WA-MPJPE ratio 0.70 with the false ×1.19, 1.34 with it declined). The same holds where the
two cues point opposite ways (``evidence["motion_opposite"]``: no layout scale explains both, the size
mismatch is the body's depth; stress seed 2, TRAM-like static bow_active: k ×1.42, σ ×0.92, a 1.5 m depth
offset, WA-MPJPE ratio 1.49 with the 30 % depth dead band). Where σ is not determined and keypoint size is
unstable only in how much, not whether (every part beyond the dead band on one side),
:func:`conservative_scale` proposes the part nearest 1. On a moving camera, where both cues ask for more
than 1 and keypoint size for more than ``exp(MOTION_OVERSHOOT)`` (×1.22) × σ, keypoint size counts only up to
that bound: an offset towards the camera inflates the body's size more than one away from it shrinks it
(stress seed 0, moving/slam 131_03 under a ×0.62 layout: k ×2.4–2.6, σ ×1.4–1.55, the right scale ×1.62,
√(k σ) ×1.9–2.0, WA-MPJPE ratio up to 1.13; below 1 the bound made seed 2's candidates worse, so it is one-sided).
The mirror bound holds for σ where it is loosely determined (relative standard error above
``MOTION_SIGMA_LOOSE_SE``, 2.5 %, half the limit at which σ is not used at all): a large depth offset of a
moving init stretches the pelvis path σ reads (stress seeds 2 and 3, GVHMR-like moving/slam: σ ×1.97 ± 3.1 % and
×2.39 ± 4.1 %, k ×1.34 and ×1.31, right ×1.46 and ×1.48; on the five stress seeds 0–4 no other moving-camera task
with σ beyond ×1.22 k had σ's error above 1.6 %).
Longer clips are calibrated as before, bit for bit.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

import numpy as np

from .scale_check import AGREED_METHOD

if TYPE_CHECKING:
    from .scale import ScaleResult

#: σ is used when its relative standard error is below this
MOTION_MAX_REL_SE = 0.05
#: on a moving camera, keypoint size counts at most exp(this) × σ where both ask for more than 1 (None: off)
MOTION_OVERSHOOT = 0.2
#: on a moving camera, where σ's relative standard error exceeds this (σ poorly determined, still used), σ counts
#: at most exp(MOTION_OVERSHOOT) × keypoint size where both ask for more than 1 (None: off)
MOTION_SIGMA_LOOSE_SE = 0.025
#: Geman–McClure σ of the fit, as a fraction of the keypoints' median box height (px)
MOTION_GM_FRAC = 0.1


def _rows(P: np.ndarray, L: np.ndarray, xh: np.ndarray, yh: np.ndarray):
    """The linear system of the module docstring: A (T, 2J, 4) over (σ, δx, δy, δz), b (T, 2J)."""
    rows, rhs = [], []
    for hat, ax in ((xh, 0), (yh, 1)):
        A = np.zeros(hat.shape + (4,))
        A[..., 0] = P[:, None, ax] - hat * P[:, None, 2]
        A[..., 1 + ax] = 1.0
        A[..., 3] = -hat
        rows.append(A)
        rhs.append(hat * L[..., 2] - L[..., ax])
    return np.concatenate(rows, 1), np.concatenate(rhs, 1)


def fit_layout_and_offset(joints_cam: np.ndarray, pelvis_cam: np.ndarray, K: np.ndarray, kp2d: np.ndarray,
                          conf: Optional[np.ndarray], iters: int = 8, min_conf: float = 0.3,
                          min_depth: float = 0.3) -> Optional[dict]:
    """``{"sigma", "se", "delta_m"}`` (module docstring), or None without enough usable keypoints.

    joints_cam (T,J,3) m and pelvis_cam (T,3) m: the init in its own camera; K (T,3,3) or (3,3) px;
    kp2d (T,J,2) px, conf (T,J) or None.
    """
    T = joints_cam.shape[0]
    K = np.broadcast_to(K, (T, 3, 3)) if K.ndim == 2 else K
    conf = np.ones(kp2d.shape[:2]) if conf is None else conf
    ok = np.isfinite(kp2d).all(-1) & np.isfinite(conf) & (conf >= min_conf)
    if ok.sum() < 8 or (ok.sum(1) >= 4).sum() < 3:
        return None
    c = np.where(ok, np.nan_to_num(conf), 0.0)
    kp = np.nan_to_num(kp2d)
    xh = (kp[..., 0] - K[:, 0, 2, None]) / K[:, 0, 0, None]
    yh = (kp[..., 1] - K[:, 1, 2, None]) / K[:, 1, 1, None]
    f2 = np.square(0.5 * (K[:, 0, 0] + K[:, 1, 1]))[:, None]
    L = joints_cam - pelvis_cam[:, None]
    A, b = _rows(pelvis_cam, L, xh, yh)
    kpv = np.where(ok[..., None], kp, np.nan)
    with np.errstate(all="ignore"):
        h = float(np.nanmedian(np.nanmax(kpv[..., 1], 1) - np.nanmin(kpv[..., 1], 1)))
    s2 = max(MOTION_GM_FRAC * (h if np.isfinite(h) else 0.0), 5.0) ** 2
    x, gm = np.array([1.0, 0.0, 0.0, 0.0]), np.ones_like(c)
    for _ in range(iters):
        Z = np.maximum(x[0] * pelvis_cam[:, None, 2] + x[3] + L[..., 2], min_depth)
        w = np.tile(c * gm * f2 / Z**2, (1, 2))
        N = np.einsum("tk,tka,tkb->ab", w, A, A)
        N += np.eye(4) * 1e-12 * max(float(np.trace(N)), 1e-12)
        x = np.linalg.solve(N, np.einsum("tk,tka,tk->a", w, A, b))
        r = np.einsum("tka,a->tk", A, x) - b
        Zn = np.maximum(x[0] * pelvis_cam[:, None, 2] + x[3] + L[..., 2], min_depth)
        e2 = (np.square(r[:, : L.shape[1]]) + np.square(r[:, L.shape[1]:])) * f2 / Zn**2
        gm = (s2 / (s2 + e2)) ** 2
    dof = max(1.0, float((w > 0).sum()) - 4.0)
    var = float((w * r**2).sum()) / dof
    try:
        se = float(np.sqrt(max(np.linalg.inv(N)[0, 0] * var, 0.0)))
    except np.linalg.LinAlgError:
        se = float("inf")
    if not (np.isfinite(x).all() and x[0] > 0):
        return None
    return {"sigma": float(x[0]), "se": se, "delta_m": [float(v) for v in x[1:]]}


def motion_scale(res: ScaleResult, joints_cam: np.ndarray, pelvis_cam: np.ndarray, K: np.ndarray, kp2d: np.ndarray,
                 conf: Optional[np.ndarray], bounds=(0.5, 2.0), deadband: float = 0.07,
                 max_rel_se: float = MOTION_MAX_REL_SE, moving: bool = False) -> ScaleResult:
    """The keypoint-size result ``res`` with its candidate decided by both cues (module docstring).

    Where σ is determined, the two cues must agree: keypoint size ``k`` (``res.raw_scale``, stable or not)
    and σ both beyond ``deadband`` on the same side of 1 give ``√(k σ)`` (clamped to ``bounds``), anything
    else gives no scale; ``moving`` (the camera travels): k counts at most ``exp(MOTION_OVERSHOOT)`` × σ where
    both exceed 1, and a loosely determined σ (relative standard error above ``MOTION_SIGMA_LOOSE_SE``) at most
    ``exp(MOTION_OVERSHOOT)`` × k. Returns ``res`` itself, its decision unchanged, when σ is not determined (its
    evidence gains the fit)."""
    fit = fit_layout_and_offset(joints_cam, pelvis_cam, K, kp2d, conf)
    if fit is None:
        return res
    k, sig = float(res.raw_scale), fit["sigma"]
    res.evidence = {**res.evidence, "motion_fit": fit, "keypoint_size_scale": k}
    if not (fit["se"] <= max_rel_se * sig and np.isfinite(k) and k > 0):
        return res
    res.method = AGREED_METHOD
    if np.sign(np.log(k)) != np.sign(np.log(sig)) or min(abs(np.log(k)), abs(np.log(sig))) < deadband:
        res.scale, res.raw_scale, res.clamped = 1.0, sig, False
        if abs(np.log(sig)) < deadband <= abs(np.log(k)):  # the layout is metric: the size mismatch is depth
            res.evidence["motion_metric"] = True
        elif abs(np.log(k)) >= deadband and np.sign(np.log(k)) != np.sign(np.log(sig)):
            # the cues point opposite ways: no layout scale explains both, the size mismatch is the body's
            # depth (a camera-space offset); the robust start removes all of it, as for a metric layout
            res.evidence["motion_opposite"] = True
        res.reason = (f"keypoint size ({k:.3f}) and image motion ({sig:.3f}) do not agree on a layout scale "
                      f"beyond ±{deadband:.0%}")
        return res
    if moving and MOTION_OVERSHOOT is not None and k > sig > 1.0 and np.log(k / sig) > MOTION_OVERSHOOT:
        # keypoint size far beyond σ: an offset towards the camera inflated the body's size; k counts up to
        # exp(MOTION_OVERSHOOT) × σ
        res.evidence["motion_overshoot"] = True
        k = sig * float(np.exp(MOTION_OVERSHOOT))
    if (moving and MOTION_OVERSHOOT is not None and MOTION_SIGMA_LOOSE_SE is not None and sig > k > 1.0
            and fit["se"] > MOTION_SIGMA_LOOSE_SE * sig and np.log(sig / k) > MOTION_OVERSHOOT):
        # σ loosely determined and far beyond keypoint size: a large depth offset of a moving init lets the
        # pelvis path stretch σ (stress seed 3, GVHMR-like moving/slam bow_active: σ ×2.39 ± 4 %, k ×1.31, the
        # right scale ×1.48); σ counts up to exp(MOTION_OVERSHOOT) × k, the mirror of the bound above
        res.evidence["motion_sigma_overshoot"] = True
        sig = k * float(np.exp(MOTION_OVERSHOOT))
    raw = float(np.sqrt(k * sig))
    s = float(np.clip(raw, *bounds))
    res.raw_scale, res.clamped = raw, s != raw
    if abs(np.log(s)) < deadband:
        res.scale = 1.0
        res.reason = (f"within the ±{deadband:.0%} dead band of the scale of keypoint size ({k:.3f}) and image "
                      f"motion ({sig:.3f})")
    else:
        res.scale, res.reason = s, f"optimum at the bound {bounds}" if res.clamped else ""
    return res


def conservative_scale(res: ScaleResult, deadband: float = 0.07, bounds=(0.5, 2.0)) -> ScaleResult:
    """A short clip's unstable keypoint-size estimate whose parts all ask for a scale on the same side.

    Where σ is not determined (``res`` unchanged by :func:`motion_scale`) and every part of the clip lies
    beyond ``deadband`` on the same side of 1, the instability is how much, not whether: the candidate is the
    part nearest 1, which every part asks for at least (stress seed 1, Human3R-like moving/slam under a ×0.61
    layout: parts 0.59-0.69, no scale, WA-MPJPE ratio 2.17). The scale guard judges it like any candidate.
    ``bounds``: the calibration's (the part is clamped to them). Anything else is returned as it is."""
    parts = res.evidence.get("keypoint_size_parts") or []
    if res.scale != 1.0 or res.method != "keypoint size" or not res.reason.startswith("unstable") or not parts:
        return res
    logs = np.log(np.asarray(parts, np.float64))
    if not (np.isfinite(logs).all() and (np.all(logs > deadband) or np.all(logs < -deadband))):
        return res
    s = float(np.clip(parts[int(np.argmin(np.abs(logs)))], *bounds))
    res.evidence = {**res.evidence, "conservative_part": s}
    res.scale, res.reason = s, f"the part of an unstable estimate nearest 1 ({s:.3f})"
    return res


__all__ = ["MOTION_MAX_REL_SE", "MOTION_SIGMA_LOOSE_SE", "conservative_scale", "fit_layout_and_offset", "motion_scale"]
