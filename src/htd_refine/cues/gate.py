"""A per-sequence gate on PVA-Net's velocity / acceleration cues: do they explain the keypoints' motion?

Why (issue 27): for a smooth, accurate initialization (GVHMR-like) the cues only help if they are better
than the init's own dynamics; under a camera the network misreads they are worse, and E_V / E_A then pull
a good motion away from the truth (full method worse than keypoints only). Neither the cues' truth nor the
init's is known at inference, but the 2D detections are an independent witness of the camera-space motion:

* observed image velocity of each joint, ``u̇_obs = Δkp2d · fps`` (px/s);
* what a camera-space velocity ``V`` (m/s) predicts for it through the projection's Jacobian at the init's
  camera-space joints ``X``: ``u̇ = f (V_xy − x̂ V_z) / Z`` with ``x̂ = X_xy / Z``;
* the residual of the cue's prediction ``e_cue`` and of the init's own velocity ``e_init`` (backward
  difference of ``X``), both low-passed alike (Gaussian σ = :data:`SMOOTH_FRAMES`, so that the detector's
  white noise does not swamp the comparison), confidence-weighted mean squares over joint-frames.

Gate ``g = clip((e_init² + ε) / (e_cue² + ε), 0.05, 1)``: 1 when the cues explain the keypoints at least as well as
the init does (a noisy TRAM-like init, a good cue — nothing changes), below 1 by the square of how much worse
they are. ``vel_conf`` and ``acc_conf`` are multiplied by ``g`` (one factor for both: an acceleration cue
whose velocities disagree with the image is not trusted either). Detector noise enters both residuals alike,
so it pulls ``g`` towards 1 (never gates on noise alone).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from .roughness import init_roughness

#: Temporal low-pass (Gaussian σ, frames at the input rate) of both residuals.
SMOOTH_FRAMES = 2.0
#: Keypoints below this confidence (in either frame of a difference) do not vote.
MIN_CONF = 0.3
#: Floor of the gate (as the uncertainty weights': a cue is down-weighted, never switched off).
MIN_GATE = 0.05
#: (px/s)²: keeps the ratio finite on a still person.
EPS_PX2 = 25.0


def image_velocity(X: np.ndarray, V: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(T,J,2) px/s: the image velocity that camera-space velocity ``V`` (T,J,3) m/s gives at camera-space
    points ``X`` (T,J,3) m under intrinsics ``K`` (T,3,3) or (3,3)."""
    K = np.broadcast_to(np.asarray(K, np.float64), (len(X), 3, 3))
    Z = np.maximum(X[..., 2:3], 0.1)
    f = np.stack((K[:, 0, 0], K[:, 1, 1]), -1)[:, None]
    return f * (V[..., :2] - X[..., :2] / Z * V[..., 2:3]) / Z


def keypoint_gate(kp2d: np.ndarray, kp2d_conf: Optional[np.ndarray], K: np.ndarray, joints_cam: np.ndarray,
                  vel: np.ndarray, fps: float) -> tuple[float, dict]:
    """(g in (0, 1], info) for cue velocities ``vel`` (T,17,3) m/s against the detections ``kp2d`` (T,17,2) px
    (``kp2d_conf`` (T,17) or None) and the init's camera-space joints ``joints_cam`` (T,17,3) m, ``fps`` Hz.
    info: the two residuals (px/s RMS) and the number of joint-frames that voted."""
    from ..core.gauss import gaussian_filter1d_nearest  # scipy.ndimage's, bit for bit, without its import (issue 22)

    X = np.asarray(joints_cam, np.float64)
    T = len(X)
    if T < 8:
        return 1.0, {"reason": "too short"}
    kp = np.asarray(kp2d, np.float64)[..., :2]
    conf = np.ones(kp.shape[:2]) if kp2d_conf is None else np.asarray(kp2d_conf, np.float64)
    obs = np.diff(kp, axis=0) * fps
    v_init = np.diff(X, axis=0) * fps
    p_cue = image_velocity(X[1:], np.asarray(vel, np.float64)[1:], np.asarray(K, np.float64)[1:]
                           if np.ndim(K) == 3 else K)
    p_init = image_velocity(X[1:], v_init, np.asarray(K, np.float64)[1:] if np.ndim(K) == 3 else K)
    w = np.minimum(conf[1:], conf[:-1])
    ok = (w >= MIN_CONF) & np.isfinite(obs).all(-1) & np.isfinite(p_cue).all(-1)
    if ok.sum() < 10 * 17:
        return 1.0, {"reason": "too few confident keypoints"}

    def res2(p):
        r = np.where(ok[..., None], obs - p, 0.0)
        r = gaussian_filter1d_nearest(r, SMOOTH_FRAMES, axis=0)
        return float(np.sum(w[ok] * np.sum(r[ok] ** 2, -1)) / np.sum(w[ok]))

    e_cue, e_init = res2(p_cue), res2(p_init)
    g = float(np.clip((e_init + EPS_PX2) / (e_cue + EPS_PX2), MIN_GATE, 1.0))
    return g, {"gate": g, "res_cue_px_s": e_cue ** 0.5, "res_init_px_s": e_init ** 0.5, "n": int(ok.sum())}


#: m/s²: the typical acceleration error of a camera-frame PVA-Net (the shipped model: RMSE 3.70 on CMU 131).
ACC_SIGMA = 4.0
#: (m/s²)² per joint vector: the missed camera share the "camera" gate tolerates before it lowers the weight — the
#: cue's own error variance 3σ². Why: E_A's weight was tuned with cues that already carry that much error, and on
#: the historic ``moving`` scene (missed share 3-14) even a small cut cost the noisy Human3R-like inits.
TOLERATED_MS = 3 * ACC_SIGMA**2


def camera_share_gate(joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float,
                      sigma: float = ACC_SIGMA, acc_cue: Optional[np.ndarray] = None,
                      tolerated: Optional[float] = None) -> tuple[float, dict]:
    """(g_acc in [0.05, 1], info): the weight of a *camera-frame* model's acceleration cue under a moving camera.

    Such a model (``dyn_frame="camera"``, the shipped one) has to infer the camera's own share of the
    camera-space acceleration from the keypoints' coherent image motion. The camera the optimiser refines with
    gives that share ``A_cam`` exactly (``camera_induced_dynamics``), so the cue's error variance is taken as
    σ² + m (sequence mean square per joint vector) and its weight as the ratio 3σ² / (3σ² + m): 1 on a tripod
    (bit-identical cues), small under strong shake.

    ``acc_cue`` None (round 2, ``gate="full-share"``): m = ‖A_cam‖², i.e. the model is assumed to miss the whole
    share. Given the cue (T,J,3) m/s² (round 3, ``gate="camera"``): m = (1 − ĉ)² ‖A_cam‖², ĉ = clip(⟨A_cue, A_cam⟩
    / ‖A_cam‖², 0, 1) the part of the share the cue already carries, and ``tolerated`` (default
    :data:`TOLERATED_MS`) of it is forgiven: g = (3σ² + tolerated) / (3σ² + m), at most 1. Why: measured on the
    benchmark's clips (benchmarks/pva_gate_values.py), the shipped model carries 55–95 % of the share under every
    hand-held regime (it was trained on the historic ``moving`` shake), and gating its cue as if it carried none
    is what cost the noisy (Human3R-like) inits on the ``moving`` scene. ĉ ≤ 1 keeps this gate ≥ round 2's."""
    from .features import camera_induced_dynamics

    X, R, t = (np.asarray(a, np.float64) for a in (joints_cam, R_w2c, t_w2c))
    if len(X) < 3:
        return 1.0, {"reason": "too short"}
    _, a_cam = camera_induced_dynamics(X, R, t, fps)
    a_cam = a_cam[1:-1]
    ms = float(np.mean(np.sum(a_cam**2, -1)))  # (m/s²)² per joint vector
    info = {"camera_acc_rms": ms**0.5}
    if ms < 1e-8:
        return 1.0, {**info, "acc_gate": 1.0}
    tol = 0.0
    if acc_cue is not None:
        captured = carried_share(np.asarray(acc_cue, np.float64)[1:-1], a_cam)
        info["captured_share"] = captured
        ms *= (1.0 - captured) ** 2
        tol = TOLERATED_MS if tolerated is None else float(tolerated)
    g = float(np.clip((3 * sigma**2 + tol) / (3 * sigma**2 + ms), MIN_GATE, 1.0))
    return g, {**info, "acc_gate": g}


#: "adaptive": an acceleration weight this close to 1 is 1. Why: a cut this small moves nothing that matters (a
#: GVHMR-like demo on a still camera recovered from its roots, weight 0.989: MPJAE 1.352 -> 1.353), and a camera
#: that barely accelerates (the real GVHMR demos' roots-recovered, smoothed camera: 0.998) then leaves the cues —
#: and the refined output — bit-identical to a tripod's. Every hand-held, pan and orbit clip of the CMU 131 regime
#: tables (seeds 0-3) is cut by more (pan 0.91-0.94, orbit 0.92-0.979 with round 2's gate): none of them moves.
NEGLIGIBLE_CUT = 0.02
#: m/s²: an init whose high-passed acceleration is above this is "rough" (the simulated Human3R-like inits: 80-112;
#: TRAM-like 20-32, GVHMR-like 3-15 on the benchmark's clips): E_A is its main smoother.
ROUGH_INIT = 50.0


#: m/s²: "consistent" goes from round 2's gate at :data:`ROUGH_INIT` to the tolerant one here, geometrically (issue 27,
#: round 5). Why: an init just above 50 still wanted round 2's cut under shake (human3r×0.5, roughness 51-56:
#: keypoints only 5.15, the tolerant gate 7.47), the step was a cliff; 75 is below every simulated Human3R-like
#: init (79-116 m/s², seeds 0-3), which keep the tolerant gate.
ROUGH_BAND_END = 75.0
#: the gates that choose round 2's cut or the tolerant one by the init's roughness (:data:`ROUGH_INIT`)
ROUGHNESS_GATES = ("adaptive", "consistent", "calibrated")


def _band_gate(g_tolerant: float, info: dict, r: float, g_full: float) -> tuple[float, dict]:
    """The acceleration weight of an init of roughness ``r`` m/s² inside (:data:`ROUGH_INIT`,
    :data:`ROUGH_BAND_END`): ``g_full^(1−λ) · g_tolerant^λ``, λ linear in ``r`` across the band."""
    lam = (r - ROUGH_INIT) / (ROUGH_BAND_END - ROUGH_INIT)
    g = float(np.clip(g_full ** (1.0 - lam) * g_tolerant**lam, MIN_GATE, 1.0))
    return g, {**info, "acc_gate": g, "band": lam}


def carried_share(acc_cue: np.ndarray, a_cam: np.ndarray) -> float:
    """ĉ in [0, 1]: the least-squares share of the camera-induced acceleration ``a_cam`` (N,J,3) m/s² that the
    cue ``acc_cue`` (N,J,3) m/s² carries, over the frames where the cue is defined (non-zero, finite). The
    person's own acceleration is uncorrelated with hand shake, so it averages out of the numerator."""
    ok = np.isfinite(acc_cue).all(-1) & (np.abs(acc_cue).sum(-1) > 0)
    den = float(np.sum(a_cam[ok] ** 2))
    if den <= 1e-12:
        return 0.0
    return float(np.clip(np.sum(acc_cue[ok] * a_cam[ok]) / den, 0.0, 1.0))


def apply_gate(cues, g: float, info: dict, g_acc: float = 1.0):
    """``cues`` with ``vel_conf`` / ``acc_conf`` multiplied by ``g`` (None = ones) and ``acc_conf`` also by
    ``g_acc``, ``meta['gate']`` = info;
    at ``g`` = 1 the arrays are the very same (a cue the gate trusts comes back bit-identical)."""
    if g >= 1.0 and g_acc >= 1.0:
        return cues.replace(meta={**cues.meta, "gate": info})
    T = cues.num_frames
    vc = np.ones((T, 17), np.float32) if cues.vel_conf is None else np.asarray(cues.vel_conf, np.float32)
    ac = np.ones((T, 17), np.float32) if cues.acc_conf is None else np.asarray(cues.acc_conf, np.float32)
    vc = vc if g >= 1.0 else (vc * g).astype(np.float32)
    return cues.replace(vel_conf=None if cues.vel_conf is None and g >= 1.0 else vc,
                        acc_conf=(ac * (g * g_acc)).astype(np.float32), meta={**cues.meta, "gate": info})


def gate_cues(cues, gate: str, joints_cam: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float, *,
              kp2d=None, kp2d_conf=None, K=None, camera_aware: bool = False):
    """``cues`` with the gates of ``gate`` applied (``predict_cues(gate=...)`` and the stream, one rule):
    "off" (unchanged); "camera" / "full-share": a camera-frame model's ``acc_conf`` times
    :func:`camera_share_gate` (with / without the share its cue carries); "adaptive": "full-share" for an init
    whose :func:`init_roughness` is at most :data:`ROUGH_INIT`, else "camera", a weight within
    :data:`NEGLIGIBLE_CUT` of 1 taken as 1; "consistent" (round 5): "adaptive" with a band
    (:func:`_band_gate`) instead of the step at :data:`ROUGH_INIT`, and ``acc_conf``
    per joint-frame times :func:`~htd_refine.cues.acc_trust.consistency_weight` (the cue's acceleration against
    the change of its own velocity), none where its sequence mean is within :data:`NEGLIGIBLE_CUT` of 1;
    "calibrated" (the default, round 6): as "consistent", with ``vel_conf`` and ``acc_conf`` times the fitted
    error model's inverse-variance weights (:mod:`htd_refine.cues.error_model`) instead of the consistency weight; a
    camera-aware model (``camera_aware``) left alone; "all": "camera" and both confidences times
    :func:`keypoint_gate` (needs ``kp2d`` (T,17,2) px, ``K``). ``joints_cam`` (T,17,3) m: the init's joints in
    the camera ``R_w2c`` (T,3,3), ``t_w2c`` (T,3) m the optimiser refines with."""
    if gate == "off":
        return cues
    g, info = keypoint_gate(kp2d, kp2d_conf, K, joints_cam, cues.vel, fps) if gate == "all" else (1.0, {})
    g_acc = 1.0
    per_joint_frame = gate in ("consistent", "calibrated")
    if not camera_aware:  # a camera-frame model guesses the camera's share of the acceleration
        full = gate == "full-share"
        if gate in ROUGHNESS_GATES:  # round 2's gate for a smooth init, the tolerant one for a rough one
            r = init_roughness(joints_cam, R_w2c, t_w2c, fps)
            info = {**info, "init_roughness": r}
            full = r <= ROUGH_INIT
        g_acc, ia = camera_share_gate(joints_cam, R_w2c, t_w2c, fps, acc_cue=None if full else cues.acc)
        if per_joint_frame and ROUGH_INIT < r < ROUGH_BAND_END:
            g_acc, ia = _band_gate(g_acc, ia, r, camera_share_gate(joints_cam, R_w2c, t_w2c, fps)[0])
        if gate in ROUGHNESS_GATES and g_acc >= 1.0 - NEGLIGIBLE_CUT:
            g_acc = ia["acc_gate"] = 1.0
        info = {**info, **ia}
    out = apply_gate(cues, g, info, g_acc)
    if per_joint_frame and not camera_aware and cues.vel is not None and cues.acc is not None:
        out = _joint_frame_weights(out, gate, cues, joints_cam, R_w2c, t_w2c, fps, kp2d_conf, info)
    return out


def _times(conf, w: np.ndarray) -> np.ndarray:
    """``conf`` (None = ones) times the weight ``w`` (T,J), float32."""
    c = np.ones(w.shape, np.float32) if conf is None else np.asarray(conf, np.float32)
    return (c * w).astype(np.float32)


def _joint_frame_weights(out, gate: str, cues, joints_cam, R_w2c, t_w2c, fps: float, kp2d_conf, info: dict):
    """``out`` with the per joint-frame weights of ``gate``: "consistent", ``acc_conf`` times
    :func:`~htd_refine.cues.acc_trust.consistency_weight` (round 5); "calibrated", ``vel_conf`` and ``acc_conf``
    times :func:`~htd_refine.cues.error_model.error_weights` of the fitted error model (round 6). A weight whose
    sequence mean is within :data:`NEGLIGIBLE_CUT` of 1 is left out (as the camera gate's snap: the real demos'
    cues stay bit-identical)."""
    f = cues.fps or fps
    if gate == "consistent":
        from .acc_trust import consistency_weight

        ws = {"acc": consistency_weight(cues.vel, cues.acc, f)}
        info = {**info, "acc_consistency_mean": float(ws["acc"].mean())}
    else:
        from .acc_trust import INCONS_FREE
        from .error_model import error_features, error_weights, shipped_params

        p = shipped_params()
        feats = error_features(cues.vel, cues.acc, f, joints_cam, R_w2c, t_w2c, kp2d_conf)
        ws = {k: error_weights(feats[k], p[k], INCONS_FREE) for k in ("vel", "acc")}
        info = {**info, **{f"{k}_error_weight_mean": float(w.mean()) for k, w in ws.items()}}
    rep = {f"{k}_conf": _times(getattr(out, f"{k}_conf"), w) for k, w in ws.items()
           if w.mean() < 1.0 - NEGLIGIBLE_CUT}
    return out.replace(**rep, meta={**out.meta, "gate": info})


__all__ = ["keypoint_gate", "camera_share_gate", "carried_share", "apply_gate", "gate_cues", "image_velocity",
           "SMOOTH_FRAMES"]
