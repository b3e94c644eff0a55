"""Post-hoc calibration of PVA-Net's predicted uncertainty (issue 27), stored in the model's ``extra``.

Why: the uncertainty heads, trained by a Gaussian NLL, rank errors only weakly and are over-confident under
hand-held shake (coverage 0.54–0.69 at nominal 0.9 there, 0.88 on a tripod): the network does not know how
much worse it gets when the camera shakes. What the camera does is known exactly at inference (the
camera-induced velocity / acceleration of every joint, :func:`htd_refine.cues.features.camera_induced_dynamics`),
so the calibrated error model per axis is

    scale² = a · σ_net² + b · d² + c + e · r² + f · m²,      error ~ Student-t(ν, scale)

with ``σ_net`` the head's std (m/s or m/s²), ``d`` the camera-induced share of that axis (same unit), ``r`` the
camera's rotation rate (velocity: angular speed |ω| rad/s; acceleration: angular acceleration |α| rad/s²,
:func:`camera_rotation_rates`), ``m`` its centre's (velocity: speed m/s; acceleration: m/s²,
:func:`camera_centre_rates`) and (a, b, c, e, f, ν) fitted by maximum likelihood on held-out clips
(``benchmarks/pva_calibration.py --fit``; a calibration without ``e``, ``f`` is round 2's). Why (round 3): the
camera's share is added back from the *init's* joints and the camera the init believes in, so its error grows
with how fast that camera turns (``ω × δX``) and travels, whatever the regime; the walking operator was
under-covered (0.70-0.73 at nominal 0.9). The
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


def calibrated_scale(std_net: np.ndarray, induced: Optional[np.ndarray], p: dict,
                     rate: Optional[np.ndarray] = None, centre: Optional[np.ndarray] = None) -> np.ndarray:
    """(…,3) Student-t scale per axis from the head's std (…,3), the camera-induced share (…,3) or None, the
    camera's rotation rate ``rate`` and its centre's ``centre`` (each (…) without the axis, or None)."""
    s2 = float(p["a"]) * np.asarray(std_net, np.float64) ** 2 + float(p["c"])
    if induced is not None:
        s2 = s2 + float(p["b"]) * np.asarray(induced, np.float64) ** 2
    if rate is not None and p.get("e"):
        s2 = s2 + float(p["e"]) * np.asarray(rate, np.float64)[..., None] ** 2
    if centre is not None and p.get("f"):
        s2 = s2 + float(p["f"]) * np.asarray(centre, np.float64)[..., None] ** 2
    return np.sqrt(s2)


def camera_centre_rates(R_w2c: np.ndarray, t_w2c: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(|Ċ| (T,) m/s, |C̈| (T,) m/s²) of the camera centres ``C = −Rᵀt``: backward / central differences, the edges
    copied from their neighbours."""
    from ..conventions import camera_centres

    C = camera_centres(np.asarray(R_w2c, np.float64), np.asarray(t_w2c, np.float64))
    T = len(C)
    v, a = np.zeros(T), np.zeros(T)
    if T > 1:
        v[1:] = np.linalg.norm(C[1:] - C[:-1], axis=-1) * fps
        v[0] = v[1]
    if T > 2:
        a[1:-1] = np.linalg.norm(C[2:] - 2 * C[1:-1] + C[:-2], axis=-1) * fps**2
        a[0], a[-1] = a[1], a[-2]
    return v, a


def camera_rotation_rates(R_w2c: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(|ω| (T,) rad/s, |α| (T,) rad/s²) of the world→camera rotations (T,3,3): backward difference of the
    relative rotation for ω, of ω for α (frame 0 copies frame 1; α's last frame copies the one before)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R_w2c, np.float64)
    T = len(R)
    w = np.zeros((T, 3))
    if T > 1:
        w[1:] = Rotation.from_matrix(np.einsum("tij,tkj->tik", R[1:], R[:-1])).as_rotvec() * fps
        w[0] = w[1]
    a = np.zeros((T, 3))
    if T > 2:
        a[1:-1] = (w[2:] - w[1:-1]) * fps
        a[0], a[-1] = a[1], a[-2]
    return np.linalg.norm(w, axis=-1), np.linalg.norm(a, axis=-1)


def t_variance_factor(nu: float) -> float:
    """Var / scale² of a Student-t with ``nu`` degrees of freedom (∞ above 2 is finite; capped for ν ≤ 2.05)."""
    return float(nu / max(nu - 2.0, 0.05))


def calibrated_conf(std_net: np.ndarray, induced: Optional[np.ndarray], p: dict,
                    rate: Optional[np.ndarray] = None, centre: Optional[np.ndarray] = None) -> np.ndarray:
    """(T,17) cue weights in [MIN_CONF, 1]: per joint-frame inverse variance (mean over axes) relative to
    ``p['ref']`` (17,), the tripod median of the calibrated variance."""
    var = np.mean(calibrated_scale(std_net, induced, p, rate, centre) ** 2, axis=-1) * t_variance_factor(p["nu"])
    ref = np.asarray(p["ref"], np.float64)[None]
    return np.clip(ref / np.maximum(var, 1e-12), MIN_CONF, 1.0).astype(np.float32)


def fit_calibration(err: np.ndarray, std_net: np.ndarray, induced: np.ndarray, max_points: int = 200_000,
                    seed: int = 0, rate: Optional[np.ndarray] = None, centre: Optional[np.ndarray] = None) -> dict:
    """Maximum-likelihood (a, b, c, ν), ``e`` when ``rate`` is given and ``f`` when ``centre`` is, of the error model
    (module doc) on flat arrays of errors, head stds, camera-induced shares (same unit), rotation and centre
    rates, subsampled to ``max_points``."""
    from scipy.optimize import minimize
    from scipy.special import gammaln

    e, s, d = (np.asarray(x, np.float64).ravel() for x in (err, std_net, induced))
    r2 = np.zeros_like(e) if rate is None else np.asarray(rate, np.float64).ravel() ** 2
    m2 = np.zeros_like(e) if centre is None else np.asarray(centre, np.float64).ravel() ** 2
    ok = np.isfinite(e) & np.isfinite(s) & np.isfinite(d) & np.isfinite(r2) & np.isfinite(m2)
    e, s, d, r2, m2 = e[ok], s[ok], d[ok], r2[ok], m2[ok]
    if len(e) > max_points:
        i = np.random.default_rng(seed).choice(len(e), max_points, replace=False)
        e, s, d, r2, m2 = e[i], s[i], d[i], r2[i], m2[i]
    c0 = float(np.median(s) ** 2 * 0.1)
    e0 = c0 / max(float(np.mean(r2)), 1e-12)  # e's unit scale: c0 at the mean rate
    f0 = c0 / max(float(np.mean(m2)), 1e-12)
    extra = [k for k, x in (("e", rate), ("f", centre)) if x is not None]

    def params(th):
        out = {"a": np.exp(th[0]), "b": np.exp(th[1]), "c": np.exp(th[2]) * c0, "nu": 2.0 + np.exp(th[3])}
        for j, k in enumerate(extra):
            out[k] = np.exp(th[4 + j]) * (e0 if k == "e" else f0)
        return out

    def nll(th):
        p = params(th)
        s2 = p["a"] * s * s + p["b"] * d * d + p["c"] + p.get("e", 0.0) * r2 + p.get("f", 0.0) * m2
        nu = p["nu"]
        ll = (gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi * s2)
              - (nu + 1) / 2 * np.log1p(e * e / s2 / nu))
        return -float(np.mean(ll))

    th0 = [0.0, np.log(0.1), 0.0, np.log(4.0)] + [0.0] * len(extra)
    # L-BFGS-B (numerical gradient): Nelder-Mead stalled with ν at its bound 2 on synthetic draws (NLL 0.446 where
    # the true parameters give 0.425), which is what round 2's fit reported on the real errors too
    r = minimize(nll, np.array(th0), method="L-BFGS-B")
    return {**{k: float(v) for k, v in params(r.x).items()}, "nll": float(r.fun), "n": int(len(e))}


def t_quantile(p: float, nu: float) -> float:
    """Two-sided quantile: |e| ≤ q·scale with probability ``p`` under Student-t(ν)."""
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.5 + p / 2, nu))



def uncertainty_outputs(lsv, lsa, extra, model, return_std, induced=(None, None), camera=(None, None)):
    """Cue confidences from the uncertainty heads' log-std (None without them) and, on request, the error scale:
    the heads' std, or with ``extra['calibration']`` (:mod:`.calibration`) the calibrated Student-t scale, whose
    variance also counts the camera-induced share ``induced`` ((T,17,3) vel, acc or None) and, for a calibration
    with rate terms, the rotation and centre rates (:func:`camera_rotation_rates`, :func:`camera_centre_rates`)
    of ``camera`` = (R_w2c (T,3,3) | None, t_w2c (T,3) m, fps)."""
    if lsv is None:
        return None, None, None, None
    vstd = np.exp(lsv.astype(np.float64))[..., None] * model.stats.vel_std.double().cpu().numpy()[None]
    astd = np.exp(lsa.astype(np.float64))[..., None] * model.stats.acc_std.double().cpu().numpy()[None]
    cal = extra.get("calibration")
    if cal:
        rv = ra = mv = ma = None
        if camera[0] is not None and any("e" in c or "f" in c for c in cal.values()):
            rv, ra = (r[:, None] for r in camera_rotation_rates(camera[0], camera[2]))  # (T,1): every joint alike
            mv, ma = (r[:, None] for r in camera_centre_rates(*camera))
        vconf = calibrated_conf(vstd, induced[0], cal["vel"], rv, mv)
        aconf = calibrated_conf(astd, induced[1], cal["acc"], ra, ma)
        vstd = calibrated_scale(vstd, induced[0], cal["vel"], rv, mv)
        astd = calibrated_scale(astd, induced[1], cal["acc"], ra, ma)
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
    "camera_rotation_rates",
    "camera_centre_rates",
    "t_quantile",
    "t_variance_factor",
    "MIN_CONF",
]
