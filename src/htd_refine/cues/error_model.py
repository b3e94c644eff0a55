"""A post-hoc error model of a camera-frame PVA-Net's cues, per joint-frame (issue 27, round 6).

Why: the shipped model has no uncertainty heads, so its ``vel_conf`` / ``acc_conf`` were None, and the round-5
weight (:func:`htd_refine.cues.acc_trust.consistency_weight`) had a hand-set scale. Here the cue's error per axis
(m/s for the velocity, m/s² for the acceleration, camera frame) is modelled as Student-t(ν, s) with

    s² = c_j + Σ_i k_i · x_i²

``c_j`` per COCO-17 joint, and ``x_i`` what is known at inference (:func:`error_features`, all per joint-frame):

* ``incons``: the cue's acceleration against the change of its own velocity, m/s² (acc_trust's ``d``);
* ``cam``: the camera-induced share of that joint's camera-space velocity (m/s) / acceleration (m/s²) in the camera
  the optimiser refines with (:func:`~htd_refine.cues.features.camera_induced_dynamics`);
* ``lowconf``: 1 − the lowest keypoint confidence of the frames the difference reads (no unit);
* ``mag``: the cue's own magnitude (m/s, m/s²): fast events are where it errs;
* ``rough``: the init's high-passed acceleration (:func:`~htd_refine.cues.gate.init_roughness`, m/s², one value
  per sequence).

(c, k, ν) are fitted by maximum likelihood (:func:`fit_error_model`) on PVA-Net *training* clips
(``benchmarks/pva_error_model.py``) and checked on held-out CMU 131. The weight (:func:`error_weights`) is the
inverse variance relative to a clean joint-frame *of the same sequence*: ``incons`` at the free band, the camera's
share at the sequence's RMS, full confidence, the cue magnitude at its per-joint training median and the
sequence's own roughness — so the weight says which joint-frames of a sequence to trust less, while how much the
sequence as a whole gets stays the camera gate's job (:mod:`htd_refine.cues.gate`).
"""
from __future__ import annotations

from functools import lru_cache
from typing import Optional

import numpy as np

#: The terms of the variance, in this order.
TERMS = ("incons", "cam", "lowconf", "mag", "rough")
#: Floor of the weights (as the gates': a cue is down-weighted, never switched off).
MIN_WEIGHT = 0.05


def _min3(conf: np.ndarray) -> np.ndarray:
    """(T,J): the lowest confidence over frames t−1, t, t+1 (edges: the frames that exist)."""
    c = np.asarray(conf, np.float64)
    out = c.copy()
    out[1:] = np.minimum(out[1:], c[:-1])
    out[:-1] = np.minimum(out[:-1], c[1:])
    return out


def error_features(vel, acc, fps: float, joints_cam, R_w2c, t_w2c, kp_conf=None) -> dict:
    """``{"vel": {term: (T,J)}, "acc": {term: (T,J)}}`` float64 (module doc) for cue velocities ``vel`` (T,J,3) m/s,
    accelerations ``acc`` (T,J,3) m/s², the init's camera-space joints ``joints_cam`` (T,J,3) m in the camera
    ``R_w2c`` (T,3,3), ``t_w2c`` (T,3) m, keypoint confidences ``kp_conf`` (T,J) or None (= 1)."""
    from .acc_trust import vel_acc_inconsistency
    from .features import camera_induced_dynamics
    from .roughness import init_roughness

    V, A = np.nan_to_num(np.asarray(vel, np.float64)), np.nan_to_num(np.asarray(acc, np.float64))
    X, R, t = (np.asarray(a, np.float64) for a in (joints_cam, R_w2c, t_w2c))
    T, J = V.shape[:2]
    d = np.nan_to_num(vel_acc_inconsistency(V, A, fps), nan=0.0)
    vi, ai = camera_induced_dynamics(X, R, t, fps)
    low = 1.0 - (np.ones((T, J)) if kp_conf is None else _min3(np.clip(kp_conf, 0.0, 1.0)))
    r = np.full((T, J), init_roughness(X, R, t, fps))
    return {"vel": {"incons": d, "cam": np.linalg.norm(vi, axis=-1), "lowconf": low,
                    "mag": np.linalg.norm(V, axis=-1), "rough": r},
            "acc": {"incons": d, "cam": np.linalg.norm(ai, axis=-1), "lowconf": low,
                    "mag": np.linalg.norm(A, axis=-1), "rough": r}}


def variance(feat: dict, p: dict, joints: Optional[np.ndarray] = None) -> np.ndarray:
    """s² per joint-frame (same shape as the features) of parameters ``p`` (``c`` (17,), ``k`` {term: value});
    ``joints`` the joint index of each entry for flat features (None: the last axis is the joint)."""
    c = np.asarray(p["c"], np.float64)
    s2 = c[joints] if joints is not None else np.broadcast_to(c, np.shape(feat[TERMS[0]])).copy()
    for name in TERMS:
        s2 = s2 + float(p["k"].get(name, 0.0)) * np.asarray(feat[name], np.float64) ** 2
    return s2


def scale(feat: dict, p: dict, joints: Optional[np.ndarray] = None) -> np.ndarray:
    """The Student-t scale s (m/s or m/s²) per joint-frame, every axis alike."""
    return np.sqrt(variance(feat, p, joints))


def reference_variance(feat: dict, p: dict, free: float) -> np.ndarray:
    """(J,) s² of a clean joint-frame of this sequence (module doc): ``incons`` = ``free``, the camera's share at its
    sequence RMS per joint, full confidence, the cue magnitude at ``p['mag_ref']`` (17,), the sequence's roughness."""
    J = np.shape(feat["incons"])[-1]
    ref = {"incons": np.full(J, float(free)), "cam": np.sqrt(np.mean(np.asarray(feat["cam"]) ** 2, axis=0)),
           "lowconf": np.zeros(J), "mag": np.asarray(p.get("mag_ref", np.zeros(J)), np.float64),
           "rough": np.asarray(feat["rough"], np.float64)[0]}
    return variance(ref, p)


def error_weights(feat: dict, p: dict, free: float) -> np.ndarray:
    """(T,J) float32 in [:data:`MIN_WEIGHT`, 1]: ``reference_variance / variance`` (module doc)."""
    w = reference_variance(feat, p, free)[None] / np.maximum(variance(feat, p), 1e-12)
    return np.clip(w, MIN_WEIGHT, 1.0).astype(np.float32)


#: The shipped model's fitted parameters (benchmarks/pva_error_model.py --write), next to its weights.
SHIPPED_PARAMS_FILE = "pva_keypoint_errors.json"


@lru_cache(maxsize=1)
def shipped_params() -> dict:
    """{"vel": params, "acc": params} of the shipped model's error model (:data:`SHIPPED_PARAMS_FILE`). Why a file
    and not the model's ``extra``: the error model is fitted after training, from the model's own outputs, and
    leaving the weights file alone keeps every other gate's cues bit-identical."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent / "weights" / SHIPPED_PARAMS_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: the shipped error model is missing (python benchmarks/pva_error_model.py "
                                f"--write {path}); use another --cue-gate")
    with open(path) as f:
        d = json.load(f)
    return {k: d[k] for k in ("vel", "acc")}


def _nll_torch(th, e2, x2, joint, n_terms):
    """Mean negative log-likelihood per axis of the Student-t model, parameters ``th`` = (log c_j ×17, log k ×m,
    log(ν − 2)); ``e2`` (N,3) squared errors, ``x2`` (N,m) squared features."""
    import torch

    c, k, nu = torch.exp(th[:17]), torch.exp(th[17:17 + n_terms]), 2.0 + torch.exp(th[-1])
    s2 = (c[joint] + x2 @ k)[:, None]
    ll = (torch.lgamma((nu + 1) / 2) - torch.lgamma(nu / 2) - 0.5 * torch.log(nu * np.pi * s2)
          - (nu + 1) / 2 * torch.log1p(e2 / (s2 * nu)))
    return -ll.mean()


def fit_error_model(err: np.ndarray, joint: np.ndarray, feats: dict, terms=TERMS, max_points: int = 300_000,
                    seed: int = 0) -> dict:
    """Maximum-likelihood parameters of the model (module doc) on flat data: ``err`` (N,3) cue − truth, ``joint``
    (N,) COCO-17 index, ``feats`` {term: (N,)}; only ``terms`` enter (the others get k = 0). L-BFGS-B on
    log-parameters with the exact gradient (torch). Returns {"c": [17], "k": {term: value}, "nu", "nll", "n"}."""
    import torch
    from scipy.optimize import minimize

    e = np.asarray(err, np.float64).reshape(-1, 3)
    x = np.stack([np.asarray(feats[t], np.float64).ravel() for t in terms], -1)
    j = np.asarray(joint, np.int64).ravel()
    ok = np.isfinite(e).all(-1) & np.isfinite(x).all(-1)
    e, x, j = e[ok], x[ok], j[ok]
    if len(e) > max_points:
        i = np.random.default_rng(seed).choice(len(e), max_points, replace=False)
        e, x, j = e[i], x[i], j[i]
    base = np.array([np.median(e[j == q] ** 2) if (j == q).any() else np.median(e**2) for q in range(17)])
    xs = np.maximum(np.mean(x**2, 0), 1e-12)  # each k starts where its term adds the median variance
    th0 = np.concatenate([np.log(np.maximum(base, 1e-8)), np.log(np.median(base) * 0.1 / xs), [np.log(3.0)]])
    e2, x2, jt = torch.from_numpy(e**2), torch.from_numpy(x**2), torch.from_numpy(j)

    def f(th):
        t = torch.tensor(th, dtype=torch.float64, requires_grad=True)
        loss = _nll_torch(t, e2, x2, jt, len(terms))
        loss.backward()
        return float(loss.detach()), t.grad.numpy().copy()

    r = minimize(f, th0, jac=True, method="L-BFGS-B", bounds=[(-30, 30)] * len(th0))
    k = dict(zip(terms, np.exp(r.x[17:17 + len(terms)]).tolist()))
    return {"c": np.exp(r.x[:17]).tolist(), "k": {t: k.get(t, 0.0) for t in TERMS}, "nu": float(2 + np.exp(r.x[-1])),
            "nll": float(r.fun), "n": int(len(e))}


__all__ = ["TERMS", "MIN_WEIGHT", "error_features", "variance", "scale", "reference_variance", "error_weights",
           "fit_error_model", "shipped_params", "SHIPPED_PARAMS_FILE"]
