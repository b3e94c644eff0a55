"""A robust start: bring the initialisation into agreement with the 2D keypoints before the solve.

An HMR initialisation can sit far from its own keypoints in camera space: a camera-space
offset of the in-camera root (a depth or position bias, another method's camera given with
``--camera``, a SLAM camera with a wrong origin). Started there, the solver meets an E_K that
is dominated by a few joints near or behind the camera plane (E_K ≈ 4·10¹² on a 27-frame clip
whose init projected 520 px from its keypoints) and stops far from every keypoint.

:func:`align_to_keypoints` is a pre-processing step, like the scale calibration: a camera-space
translation δ_t of the whole body per frame, fitted to the keypoints as SMPLify initialises its
camera, one per sequence (clips under 10 s) or smoothed over 5 s windows, and applied only when the init projects far
from its keypoints (``gate``). Per frame, with normalised keypoint coordinates ``x̂ = K⁻¹[u, v, 1]``
and camera-space joints ``X``, the projection of ``X + δ`` meets ``x̂`` when
``(X + δ)_xy − x̂ (X + δ)_z = 0``: two linear equations per joint in δ (3 unknowns), solved in
closed form, reweighted by 1/depth² (so residuals are image errors) and by a Geman–McClure kernel
``ρ(r) = r² / (r² + σ²)`` (a few wrong keypoints cannot pull the body; IRLS, a few iterations).
The depth component comes from the body's projected size, so a body that is too near or too far is
moved along the ray. The aligned sequence is the init that the refinement's energy (the paper's,
unchanged) then starts from and is anchored to, as it is for the scale calibration.

:func:`gm_start` is the approach for the LM solver when the start was far (or on the guard's
retry, :mod:`.guard`): a few LM rounds on the energy with E_K's confidences reweighted by the
Geman–McClure kernel at a decreasing σ (continuation: 100, 40 reference px), each started where
the last ended; the final solve then minimises the paper's energy from there, so the energy at the
optimum is the paper's.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import numpy as np

from ..conventions import project, world_to_camera
from ..sequence import MotionSequence

#: the init's median 2D-centroid error, as a fraction of the keypoints' median box height, above which
#: the start is aligned (real GVHMR demos: ≈ 0.03 total error; a 0.3 m lateral camera-space offset at 4 m ≈ 0.2)
START_GATE = 0.1
#: Geman–McClure σ (px of the frame's own camera, relative to the box height) of the alignment
GM_SIGMA_FRAC = 0.1
#: continuation σ of :func:`gm_start` (reference px, E_K's unit)
GM_SCHEDULE = (100.0, 40.0)


def _np(x):
    import torch

    return x.detach().cpu().double().numpy() if torch.is_tensor(x) else np.asarray(x, np.float64)


def keypoint_misfit(joints_cam: np.ndarray, K: np.ndarray, kp2d: np.ndarray, conf: np.ndarray, min_conf: float = 0.3,
                    centroid: bool = False):
    """(per-frame confidence-weighted mean px error (T,), per-frame keypoint box height px (T,), usable frames (T,)).

    Joints at less than 0.1 m depth count as 10⁴ px (behind the camera). ``centroid``: the error of the
    weighted 2D centroids only (where the body is in the image, not its size or pose)."""
    z = joints_cam[..., 2]
    uv = project(joints_cam, K, 0.1, near="unit", full_k=True)
    ok = np.isfinite(kp2d).all(-1) & np.isfinite(conf) & (conf >= min_conf)
    w = np.where(ok, np.nan_to_num(conf), 0.0)
    err = np.where(z > 0.1, np.linalg.norm(np.nan_to_num(uv - kp2d), axis=-1), 1e4)
    ws = w.sum(1)
    good = (ok.sum(1) >= 4) & (ws > 0)
    if centroid:
        d = ((np.nan_to_num(uv - kp2d)) * w[..., None]).sum(1) / np.maximum(ws, 1e-9)[:, None]
        err_c = np.where((z > 0.1).all(1), np.linalg.norm(d, axis=-1), 1e4)
        e = np.where(good, err_c, np.nan)
    else:
        e = np.where(good, (err * w).sum(1) / np.maximum(ws, 1e-9), np.nan)
    kpv = np.where(ok[..., None], kp2d, np.nan)
    with np.errstate(all="ignore"):
        h = np.nanmax(kpv[..., 1], 1) - np.nanmin(kpv[..., 1], 1)
        wdt = np.nanmax(kpv[..., 0], 1) - np.nanmin(kpv[..., 0], 1)
    h = np.where(good, np.maximum(np.nan_to_num(h), np.nan_to_num(wdt)), np.nan)
    return e, h, good


def fit_translation(joints_cam: np.ndarray, K: np.ndarray, kp2d: np.ndarray, conf: np.ndarray, sigma_px: np.ndarray,
                    iters: int = 10, min_conf: float = 0.3, min_depth: float = 0.3,
                    dz: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame camera-space translation δ (T,3) that moves the projected joints onto the keypoints.

    Closed-form weighted least squares on the linearised projection, reweighted by depth and a
    Geman–McClure kernel of scale ``sigma_px`` (T,) px (module docstring). ``dz`` (T,): the depth
    component held at these values (only x, y solved). Returns (δ, weight (T,)):
    the weight is the sum of the final per-joint weights (0 on a frame without usable keypoints).
    """
    T = joints_cam.shape[0]
    K = np.broadcast_to(K, (T, 3, 3)) if K.ndim == 2 else K
    f = 0.5 * (K[:, 0, 0] + K[:, 1, 1])
    ok = np.isfinite(kp2d).all(-1) & np.isfinite(conf) & (conf >= min_conf)
    c = np.where(ok, np.nan_to_num(conf), 0.0)
    kp = np.nan_to_num(kp2d)
    xh = (kp[..., 0] - K[:, 0, 2, None]) / K[:, 0, 0, None]
    yh = (kp[..., 1] - K[:, 1, 2, None]) / K[:, 1, 1, None]
    X, Y, Z = joints_cam[..., 0], joints_cam[..., 1], joints_cam[..., 2]
    delta = np.zeros((T, 3))
    # start: depth kept, body centred on the keypoints' centroid at its own mean depth
    gm = np.ones_like(c)
    wsum = np.zeros(T)
    for _ in range(iters):
        Zd = np.maximum(Z + delta[:, 2:3], min_depth)
        w = c * gm / Zd**2
        # rows: [1, 0, -x̂] δ = x̂ Z − X ; [0, 1, -ŷ] δ = ŷ Z − Y
        A = np.zeros((T, 3, 3))
        b = np.zeros((T, 3))
        for hat, P, axis in ((xh, X, 0), (yh, Y, 1)):
            row = np.zeros(hat.shape + (3,))
            row[..., axis] = 1.0
            row[..., 2] = -hat
            rhs = hat * Z - P
            A += np.einsum("tj,tja,tjb->tab", w, row, row)
            b += np.einsum("tj,tja,tj->ta", w, row, rhs)
        if dz is not None:  # depth held: the x and y rows alone, ``δ_xy = Σ w (x̂ (Z + dz) − X) / Σ w``
            ws = np.maximum(w.sum(1), 1e-12)
            new = np.stack(((w * (xh * (Z + dz[:, None]) - X)).sum(1) / ws,
                            (w * (yh * (Z + dz[:, None]) - Y)).sum(1) / ws, dz), -1)
        else:
            A += np.eye(3) * 1e-9 * np.maximum(np.trace(A, axis1=1, axis2=2), 1e-12)[:, None, None]
            new = np.linalg.solve(A, b[..., None])[..., 0]
        usable = ok.sum(1) >= 4
        delta = np.where(usable[:, None] & np.isfinite(new).all(-1, keepdims=True), new, 0.0)
        # image residuals after the move (px), for the Geman–McClure weights
        Zn = np.maximum(Z + delta[:, 2:3], min_depth)
        ex = ((X + delta[:, :1]) / Zn - xh) * f[:, None]
        ey = ((Y + delta[:, 1:2]) / Zn - yh) * f[:, None]
        r2 = ex**2 + ey**2
        s2 = np.square(sigma_px)[:, None]
        gm = (s2 / (s2 + r2)) ** 2
        wsum = np.where(usable, (c * gm).sum(1), 0.0)
    return delta, wsum


def _smooth(delta: np.ndarray, weight: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Weighted Gaussian smoothing of δ over time (frames without weight take their neighbours');
    a clip shorter than two σ gets one δ, the weighted mean."""
    from scipy.ndimage import gaussian_filter1d

    if weight.sum() <= 0:
        return np.zeros_like(delta)
    if delta.shape[0] < 2 * sigma_frames:
        return np.broadcast_to((delta * weight[:, None]).sum(0) / weight.sum(), delta.shape).copy()
    num = gaussian_filter1d(delta * weight[:, None], sigma_frames, axis=0, mode="nearest")
    den = gaussian_filter1d(weight, sigma_frames, mode="nearest")
    out = num / np.maximum(den, 1e-12)[:, None]
    if not np.isfinite(out).all():  # far from every weighted frame: the weighted mean
        out = np.where(np.isfinite(out), out, (delta * weight[:, None]).sum(0) / weight.sum())
    return out


def align_to_keypoints(seq: MotionSequence, joints_world, cues, gate: float = START_GATE, window_s: float = 5.0,
                       min_gain: float = 0.3, force: bool = False,
                       depth_deadband: float = 0.3) -> tuple[MotionSequence, dict]:
    """The sequence with its camera-space root moved onto the keypoints, and what was done (module docstring).

    joints_world (T,17,3): COCO-17 of ``seq`` (world, m). Returns ``(seq, info)``; ``seq`` is returned
    as it is (the same object) unless the init's median misfit exceeds ``gate`` × the median box
    height (or ``force``) and the alignment lowers the median misfit by at least ``min_gain``.
    """
    info: dict = {"applied": False, "gate": gate}
    if cues is None or cues.kp2d is None:
        info["reason"] = "no 2D keypoints"
        return seq, info
    R, t, K = _np(seq.R_w2c), _np(seq.t_w2c), _np(seq.K)
    Jc = world_to_camera(_np(joints_world), R, t)
    kp = np.asarray(cues.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if cues.kp2d_conf is None else np.asarray(cues.kp2d_conf, np.float64)
    e0, h, good = keypoint_misfit(Jc, K, kp, conf)
    if good.sum() < 2:
        info["reason"] = "too few frames with confident keypoints"
        return seq, info
    c0, _, _ = keypoint_misfit(Jc, K, kp, conf, centroid=True)
    med0, hmed, cmed = float(np.nanmedian(e0)), float(np.nanmedian(h)), float(np.nanmedian(c0))
    info.update(misfit_px=med0, box_height_px=hmed, misfit_rel=cmed / max(hmed, 1e-9), centroid_misfit_px=cmed)
    # the gate is where the body is (its 2D centroid), not its size: a size mismatch alone is what a
    # layout scale or the init's pose causes (scale.py decides), not an offset
    if not force and not cmed > gate * hmed:
        info["reason"] = f"init centred within {gate:.0%} of the keypoint box height of its keypoints"
        return seq, info
    sigma = np.full(Jc.shape[0], max(GM_SIGMA_FRAC * hmed, 5.0))
    delta, w = fit_translation(Jc, K, kp, conf, sigma)
    sig_t = max(1.0, window_s * float(seq.fps))
    delta = _smooth(delta, w, sig_t)
    # Depth from the projected size is biased by the init's pose errors (a Human3R-like init projected
    # 13 % small at the right depth) and cannot be told from a layout scale the calibration declined
    # (moving the body in depth then bends the world path): only the part beyond ``depth_deadband`` of
    # the depth is applied (soft threshold), and x, y are solved again with that depth held.
    Z = np.median(Jc[..., 2], axis=1)
    rel = delta[:, 2] / np.maximum(Z, 0.1)
    dz = np.sign(rel) * np.maximum(np.abs(rel) - depth_deadband, 0.0) * np.maximum(Z, 0.1)
    delta, w = fit_translation(Jc, K, kp, conf, sigma, dz=dz)
    delta = _smooth(delta, w, sig_t)
    e1, _, _ = keypoint_misfit(Jc + delta[:, None], K, kp, conf)
    med1 = float(np.nanmedian(e1))
    info.update(
        misfit_px_after=med1,
        offset_mean_m=delta.mean(0).tolist(),
        offset_rms_m=float(np.sqrt(np.square(delta).sum(-1).mean())),
    )
    if not (np.isfinite(med1) and med1 < (1.0 - min_gain) * med0):
        info["reason"] = f"alignment does not lower the misfit enough ({med0:.1f} -> {med1:.1f} px)"
        return seq, info
    # camera-space δ_t of every point = world R_tᵀ δ_t on the root translation
    moved = np.asarray(seq.transl, np.float64) + np.einsum("tji,tj->ti", R, delta)
    info.update(applied=True, reason="")
    return seq.replace(transl=moved.astype(np.asarray(seq.transl).dtype)), info


def depth_deadband_for(scale_evidence: Optional[dict]) -> float:
    """The depth dead band of :func:`align_to_keypoints` given the scale calibration's evidence.

    0 when a short clip's image motion called the layout metric where keypoint size did not, or the two
    pointed opposite ways (:mod:`.scale_motion`, ``motion_metric`` / ``motion_opposite``: the size mismatch is
    the body's depth, all of it is removed);
    0.15 when a clip of 4 s or more had a keypoint-size scale declined because the velocity cue
    contradicts it (the camera-space motion is metric, so the size mismatch is the body's depth); 0.3
    otherwise (on short clips the velocity cue decides nothing, and a declined layout scale and a
    depth error look the same)."""
    ev = scale_evidence or {}
    if ev.get("motion_metric") or ev.get("motion_opposite"):
        return 0.0
    return 0.15 if ev.get("velocity_contradicts") else 0.3


def gm_weights(kp_proj, kp2d, conf, scale, sigma_ref: float):
    """E_K confidences × Geman–McClure IRLS weights ``(σ² / (σ² + r²))²`` at residuals r (reference px)."""
    import torch

    r2 = ((kp_proj - kp2d) * scale[:, None, None]).square().sum(-1)
    r2 = torch.nan_to_num(r2, nan=0.0, posinf=1e12)
    w = (sigma_ref**2 / (sigma_ref**2 + r2)).square()
    return w if conf is None else conf * w


def gm_start(run_lm, targets, project_params, schedule=GM_SCHEDULE, iters: int = 8) -> tuple[Optional[dict], list]:
    """Continuation on a Geman–McClure E_K for the LM solver (module docstring).

    run_lm(targets, start, max_iters) -> params: one LM solve of the energy with those cue tensors from
    ``start`` (None = the init); project_params(params) -> (projected COCO-17 px (T,17,2), per-frame
    E_K scale f_ref/f (T,)). Returns (the start for the final solve, one info row per round).
    """
    start, rows = None, []
    for sigma in schedule:
        if start is None:
            proj, scale = project_params(None)
        else:
            proj, scale = project_params(start)
        conf = gm_weights(proj, targets.kp2d, targets.kp2d_conf, scale, float(sigma))
        t2 = replace(targets, kp2d_conf=conf)
        start = run_lm(t2, start, iters)
        rows.append({"sigma_ref_px": float(sigma), "mean_weight": float(conf.mean())})
    return start, rows
