"""Post-hoc calibration of PVA-Net's predicted uncertainty (issue 27), stored in the model's ``extra``.

Why: the uncertainty heads, trained by a Gaussian NLL, rank errors only weakly and are over-confident under
hand-held shake (coverage 0.54–0.69 at nominal 0.9 there, 0.88 on a tripod): the network does not know how
much worse it gets when the camera shakes. What the camera does is known exactly at inference (the
camera-induced velocity / acceleration of every joint, :func:`htd_refine.cues.features.camera_induced_dynamics`),
so the calibrated error model per axis is

    scale² = a · σ_net² + b · d² + c,      error ~ Student-t(ν, scale)

with ``σ_net`` the head's std (m/s or m/s²), ``d`` the camera-induced share of that axis (same unit) and
(a, b, c, ν) fitted by maximum likelihood on held-out clips (``benchmarks/pva_calibration.py --fit``). The
Student-t carries the heavy tails a Gaussian misses, so its quantiles can match the errors' at every level.
The cue weight is the inverse variance relative to the per-joint median on tripod clips (``ref``): a typical
tripod joint-frame keeps E_V / E_A's tuned weight, a shaken or uncertain one weighs less.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

#: Floor of the cue confidences from the uncertainty heads (a cue is down-weighted, never switched off).
MIN_CUE_CONF = 0.05
MIN_CONF = MIN_CUE_CONF


def conf_from_logstd(logstd: np.ndarray, ref: Optional[np.ndarray]) -> np.ndarray:
    """Cue weights (T,17) in [MIN_CUE_CONF, 1] from the predicted log std (T,17): inverse variance
    relative to ``ref`` (17,) (the model's typical log std on tripod training windows, ``extra``), so a
    joint-frame the network expects to get wrong weighs less, and a typical one keeps E_V / E_A's
    tuned weight. ``ref`` None: the sequence's own per-joint median."""
    ls = np.asarray(logstd, np.float64)
    r = np.median(ls, axis=0) if ref is None else np.asarray(ref, np.float64)
    return np.clip(np.exp(2.0 * (r[None] - ls)), MIN_CUE_CONF, 1.0).astype(np.float32)


def calibrated_scale(std_net: np.ndarray, induced: Optional[np.ndarray], p: dict) -> np.ndarray:
    """(…,3) Student-t scale per axis from the head's std (…,3) and the camera-induced share (…,3) or None."""
    s2 = float(p["a"]) * np.asarray(std_net, np.float64) ** 2 + float(p["c"])
    if induced is not None:
        s2 = s2 + float(p["b"]) * np.asarray(induced, np.float64) ** 2
    return np.sqrt(s2)


def t_variance_factor(nu: float) -> float:
    """Var / scale² of a Student-t with ``nu`` degrees of freedom (∞ above 2 is finite; capped for ν ≤ 2.05)."""
    return float(nu / max(nu - 2.0, 0.05))


def calibrated_conf(std_net: np.ndarray, induced: Optional[np.ndarray], p: dict) -> np.ndarray:
    """(T,17) cue weights in [MIN_CONF, 1]: per joint-frame inverse variance (mean over axes) relative to
    ``p['ref']`` (17,), the tripod median of the calibrated variance."""
    var = np.mean(calibrated_scale(std_net, induced, p) ** 2, axis=-1) * t_variance_factor(p["nu"])
    ref = np.asarray(p["ref"], np.float64)[None]
    return np.clip(ref / np.maximum(var, 1e-12), MIN_CONF, 1.0).astype(np.float32)


def fit_calibration(err: np.ndarray, std_net: np.ndarray, induced: np.ndarray, max_points: int = 200_000,
                    seed: int = 0) -> dict:
    """Maximum-likelihood (a, b, c, ν) of the error model (module doc) on flat arrays of errors, head stds and
    camera-induced shares (same unit), subsampled to ``max_points``."""
    from scipy.optimize import minimize
    from scipy.special import gammaln

    e, s, d = (np.asarray(x, np.float64).ravel() for x in (err, std_net, induced))
    ok = np.isfinite(e) & np.isfinite(s) & np.isfinite(d)
    e, s, d = e[ok], s[ok], d[ok]
    if len(e) > max_points:
        i = np.random.default_rng(seed).choice(len(e), max_points, replace=False)
        e, s, d = e[i], s[i], d[i]
    c0 = float(np.median(s) ** 2 * 0.1)

    def nll(th):
        a, b, c, nu = np.exp(th[0]), np.exp(th[1]), np.exp(th[2]) * c0, 2.0 + np.exp(th[3])
        s2 = a * s * s + b * d * d + c
        z2 = e * e / s2
        ll = (gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi * s2)
              - (nu + 1) / 2 * np.log1p(z2 / nu))
        return -float(np.mean(ll))

    r = minimize(nll, np.array([0.0, np.log(0.1), 0.0, np.log(4.0)]), method="Nelder-Mead",
                 options={"maxiter": 2000, "xatol": 1e-4, "fatol": 1e-7})
    a, b, c, nu = np.exp(r.x[0]), np.exp(r.x[1]), np.exp(r.x[2]) * c0, 2.0 + np.exp(r.x[3])
    return {"a": float(a), "b": float(b), "c": float(c), "nu": float(nu), "nll": float(r.fun), "n": int(len(e))}


def t_quantile(p: float, nu: float) -> float:
    """Two-sided quantile: |e| ≤ q·scale with probability ``p`` under Student-t(ν)."""
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.5 + p / 2, nu))



def uncertainty_outputs(lsv, lsa, extra, model, return_std, induced=(None, None)):
    """Cue confidences from the uncertainty heads' log-std (None without them) and, on request, the error scale:
    the heads' std, or with ``extra['calibration']`` (:mod:`.calibration`) the calibrated Student-t scale, whose
    variance also counts the camera-induced share ``induced`` ((T,17,3) vel, acc or None)."""
    if lsv is None:
        return None, None, None, None
    vstd = np.exp(lsv.astype(np.float64))[..., None] * model.stats.vel_std.double().cpu().numpy()[None]
    astd = np.exp(lsa.astype(np.float64))[..., None] * model.stats.acc_std.double().cpu().numpy()[None]
    cal = extra.get("calibration")
    if cal:
        vconf, aconf = calibrated_conf(vstd, induced[0], cal["vel"]), calibrated_conf(astd, induced[1], cal["acc"])
        vstd, astd = calibrated_scale(vstd, induced[0], cal["vel"]), calibrated_scale(astd, induced[1], cal["acc"])
    else:
        vconf = conf_from_logstd(lsv, extra.get("logstd_ref_vel"))
        aconf = conf_from_logstd(lsa, extra.get("logstd_ref_acc"))
    return (vconf, aconf, vstd, astd) if return_std else (vconf, aconf, None, None)


__all__ = [
    "uncertainty_outputs",
    "conf_from_logstd",
    "MIN_CUE_CONF",
    "calibrated_scale",
    "calibrated_conf",
    "fit_calibration",
    "t_quantile",
    "t_variance_factor",
    "MIN_CONF",
]
