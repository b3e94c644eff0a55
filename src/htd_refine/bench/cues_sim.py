"""Simulated cues: detector-like 2D keypoints and PVA-Net-like camera-space velocities/accelerations.

* 2D keypoints (:class:`Kp2dNoise`): the GT COCO-17 projection plus temporally correlated
  error (AR(1) per joint and axis) with a small white part, outlier runs, occlusion events
  (runs of frames where a limb group drifts and gets a low confidence), left/right swaps, and
  a confidence that decreases with the error. The defaults meet ViTPose-L on EMDB together
  (PCK@10 95.5, PCK@5 78.8, 2D ACCEL 4.9 px/frame², paper supp. Table 7).
* velocity / acceleration (:class:`DynamicsNoise`): the GT camera-space COCO-17 finite
  differences (paper eq. 3-4; m/s and m/s²) plus per-component noise from a two-Gaussian
  mixture whose widths are relative to the PCE range ``W = r_max − r_min``; its three numbers
  are solved from the paper's PCE@0.10/0.05/0.01 targets (:func:`fit_mixture_to_pce`), so that
  the simulated cues score those PCEs by construction (EMDB row by default).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf

from ..conventions import project, world_to_camera

try:  # the metric lives in htd_refine.metrics; this fallback keeps the module usable alone
    from ..metrics.pce import pce, pce_range
except ImportError:  # pragma: no cover
    def pce_range(reference_values, low_percentile=0.1, high_percentile=99.9):
        v = np.asarray(reference_values, np.float64).ravel()
        v = v[np.isfinite(v)]
        lo, hi = np.percentile(v, [low_percentile, high_percentile])
        return float(lo), float(hi)

    def pce(pred, gt, r_min, r_max, taus=(0.10, 0.05, 0.01)):
        err = np.abs(np.asarray(pred, np.float64) - np.asarray(gt, np.float64))
        ok = np.isfinite(gt)
        return {float(t): float((err[ok] < t * (r_max - r_min)).mean() * 100) for t in taus}

TAUS = (0.10, 0.05, 0.01)
#: Paper supp. Table (PVA-Net PCE, %), at τ = 0.10 / 0.05 / 0.01.
PCE_TARGETS = {
    "emdb": {"vel": (98.2, 93.0, 68.2), "acc": (99.6, 98.4, 82.3)},
    "rich": {"vel": (99.9, 98.7, 81.9), "acc": (100.0, 99.7, 89.1)},
}

#: COCO-17 groups an occlusion hides together.
OCCLUSION_GROUPS = (
    (0, 1, 2, 3, 4),
    (5, 7, 9),
    (6, 8, 10),
    (11, 13, 15),
    (12, 14, 16),
    (9,),
    (10,),
    (15, 16),
    (11, 12, 13, 14, 15, 16),
)


@dataclass
class Kp2dNoise:
    """2D keypoint noise of a video detector (pixels of the full image); see :func:`simulate_kp2d`.

    The error of a real detector is mostly *slow*: a keypoint sits a few pixels off for many
    frames (the same image evidence gives the same mistake), plus a small per-frame flicker.
    White noise of the same size would give a 2D ACCEL several times too high (measured:
    12.2 px/frame² for white noise at PCK@5 79 against ViTPose-L's 4.9 on EMDB).

    corr_px / corr_s: per-axis std and time constant (s) of the correlated part, an AR(1)
        process per joint and axis (``rho = exp(-dt / corr_s)``, so it is the same motion of
        the error at any frame rate).
    inlier_px: std of the white (per-frame) part; the name is kept from the white-noise model.
    outlier_prob / outlier_px / outlier_len_s: probability per joint and frame that a wrong
        detection starts, its per-axis offset std (a fixed offset for the run) and its length (s).
    occlusions_per_s: expected occlusion events per second; each hides one group of
        :data:`OCCLUSION_GROUPS` for U(occlusion_len_s) seconds, adding a smooth drift of
        ``occlusion_px`` and setting the confidence to U(occlusion_conf).
    swaps_per_s / swap_len_s / swap_conf: left/right confusions (a whole limb pair exchanged
        for U(swap_len_s) seconds, confidence ×swap_conf).
    conf_max: confidence of a perfect detection; it falls off with the error as
        ``conf_max · exp(−err² / (2 conf_err_px²))`` plus N(0, conf_noise), clipped to [0, 1].
    outside_conf: confidence multiplier for keypoints outside the image.

    Defaults: calibrated so that the scenes of :mod:`htd_refine.bench.scenes` (1080×1920
    phone images) score ViTPose-L on EMDB together: PCK@10 95.5, PCK@5 78.8, 2D ACCEL
    4.9 px/frame² (paper supp. Table 7); measured figures in docs/pva.md.
    """

    inlier_px: float = 0.9
    corr_px: float = 2.5
    corr_s: float = 0.15
    outlier_prob: float = 0.008
    outlier_px: float = 12.0
    outlier_len_s: tuple[float, float] = (0.03, 0.2)
    occlusions_per_s: float = 0.2
    occlusion_len_s: tuple[float, float] = (0.2, 1.0)
    occlusion_px: float = 15.0
    occlusion_conf: tuple[float, float] = (0.05, 0.35)
    swaps_per_s: float = 0.05
    swap_len_s: tuple[float, float] = (0.1, 0.5)
    swap_conf: float = 0.6
    conf_max: float = 0.95
    conf_err_px: float = 15.0
    conf_noise: float = 0.03
    outside_conf: float = 0.2


#: Left/right COCO-17 pairs a detector confuses (a swap exchanges one limb: its pairs together).
SWAP_LIMBS = (((5, 6), (7, 8), (9, 10)), ((11, 12), (13, 14), (15, 16)), ((13, 14), (15, 16)), ((9, 10),), ((15, 16),))


def ar1_noise(rng: np.random.Generator, shape, std: float, tau_s: float, fps: float) -> np.ndarray:
    """Stationary AR(1) noise along axis 0: marginal std ``std``, correlation exp(−|Δt|/tau_s)."""
    n = rng.standard_normal(shape)
    if tau_s <= 0 or shape[0] < 2:
        return n * std
    rho = float(np.exp(-1.0 / (tau_s * fps)))
    from scipy.signal import lfilter

    x = lfilter([np.sqrt(1 - rho**2)], [1.0, -rho], n[1:], axis=0, zi=(rho * n[:1])[None].reshape(1, *shape[1:]))[0]
    return np.concatenate((n[:1], x), 0) * std


@dataclass
class DynamicsNoise:
    """Velocity / acceleration cue noise: mixture (1−p)·N(0, (a·W)²) + p·N(0, (b·W)²) per component.

    vel_pce / acc_pce: target PCE (%) at τ = 0.10/0.05/0.01 (:data:`PCE_TARGETS`); a, b, p are
    solved from them. ``W`` is the PCE range of the reference distribution passed to
    :func:`simulate_cues` (or, if none, of this sequence's GT).
    """

    vel_pce: tuple[float, float, float] = PCE_TARGETS["emdb"]["vel"]
    acc_pce: tuple[float, float, float] = PCE_TARGETS["emdb"]["acc"]


def mixture_pce(params: Sequence[float], taus: Sequence[float] = TAUS) -> np.ndarray:
    """Analytic PCE (%) of the zero-mean mixture (a, b, p) (widths in units of W) at each τ."""
    a, b, p = params
    taus = np.asarray(taus, np.float64)
    return 100.0 * ((1 - p) * erf(taus / (a * np.sqrt(2))) + p * erf(taus / (b * np.sqrt(2))))


def fit_mixture_to_pce(targets: Sequence[float], taus: Sequence[float] = TAUS) -> tuple[float, float, float]:
    """Solve (a, b, p) — inlier width, outlier width (units of W), outlier share — from three PCE targets."""
    targets = np.minimum(np.asarray(targets, np.float64), 99.999)

    def res(x):
        a, b, p = np.exp(x[0]), np.exp(x[0]) + np.exp(x[1]), 1 / (1 + np.exp(-x[2]))
        return mixture_pce((a, b, p), taus) - targets

    x0 = np.array([np.log(0.01), np.log(0.03), -2.0])
    x = least_squares(res, x0, method="lm").x
    return float(np.exp(x[0])), float(np.exp(x[0]) + np.exp(x[1])), float(1 / (1 + np.exp(-x[2])))


def _mixture_noise(rng, shape, a, b, p) -> np.ndarray:
    out = rng.standard_normal(shape) * a
    big = rng.random(shape) < p
    out[big] = rng.standard_normal(int(big.sum())) * b
    return out


def camera_dynamics(coco_cam: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """GT camera-space velocity (T,17,3) m/s and acceleration (T,17,3) m/s², NaN on invalid frames.

    Velocity (eq. 3) is valid from frame 1, acceleration (eq. 4) on frames 1..T-2 (conventions).
    """
    vel = np.full_like(coco_cam, np.nan)
    acc = np.full_like(coco_cam, np.nan)
    vel[1:] = (coco_cam[1:] - coco_cam[:-1]) * fps
    acc[1:-1] = (coco_cam[2:] - 2 * coco_cam[1:-1] + coco_cam[:-2]) * fps**2
    return vel, acc


def simulate_kp2d(
    coco_world: np.ndarray,
    R_w2c: np.ndarray,
    t_w2c: np.ndarray,
    K: np.ndarray,
    image_size,
    fps: float,
    rng: np.random.Generator,
    cfg: Kp2dNoise = Kp2dNoise(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noisy detections. Returns kp2d (T,17,2) px, conf (T,17) in [0,1], and the GT projection (T,17,2) px.

    Error = AR(1) correlated part + white part + outlier runs (fixed offset) + occlusion drift,
    then left/right swaps on the noisy points; durations are in seconds so that the same
    detector is simulated at any frame rate (see :class:`Kp2dNoise`).
    """
    T = coco_world.shape[0]
    pc = world_to_camera(coco_world, R_w2c, t_w2c)
    uv = project(pc, K, 1e-3, full_k=True)
    err = ar1_noise(rng, (T, 17, 2), cfg.corr_px, cfg.corr_s, fps) + rng.standard_normal((T, 17, 2)) * cfg.inlier_px
    starts = np.argwhere(rng.random((T, 17)) < cfg.outlier_prob)
    for t, j in starts:
        L = max(1, int(round(rng.uniform(*cfg.outlier_len_s) * fps)))
        err[t : t + L, j] += rng.standard_normal(2) * cfg.outlier_px
    occ = np.zeros((T, 17), bool)
    for _ in range(rng.poisson(cfg.occlusions_per_s * T / fps)):
        g = OCCLUSION_GROUPS[rng.integers(len(OCCLUSION_GROUPS))]
        L = max(1, int(rng.uniform(*cfg.occlusion_len_s) * fps))
        s = int(rng.integers(0, max(1, T - L)))
        occ[s : s + L, list(g)] = True
    # An occluded keypoint drifts smoothly (detectors guess coherently), not white.
    if occ.any():
        drift = ar1_noise(rng, (T, 17, 2), cfg.occlusion_px, 0.5, fps)
        err[occ] += drift[occ]
    kp = uv + err
    swapped = np.zeros((T, 17), bool)
    for _ in range(rng.poisson(cfg.swaps_per_s * T / fps)):
        limb = SWAP_LIMBS[rng.integers(len(SWAP_LIMBS))]
        L = max(1, int(rng.uniform(*cfg.swap_len_s) * fps))
        s = int(rng.integers(0, max(1, T - L)))
        for lf, rt in limb:
            kp[s : s + L, [lf, rt]] = kp[s : s + L, [rt, lf]]
            swapped[s : s + L, [lf, rt]] = True
    e = np.linalg.norm(kp - uv, axis=-1)
    conf = cfg.conf_max * np.exp(-(e**2) / (2 * cfg.conf_err_px**2)) + rng.standard_normal((T, 17)) * cfg.conf_noise
    conf[swapped] *= cfg.swap_conf  # a detector is less sure where left and right look alike
    conf[occ] = rng.uniform(*cfg.occlusion_conf, size=int(occ.sum()))
    w, h = image_size
    outside = (uv[..., 0] < 0) | (uv[..., 0] >= w) | (uv[..., 1] < 0) | (uv[..., 1] >= h) | (pc[..., 2] <= 0.1)
    conf[outside] *= cfg.outside_conf
    return kp.astype(np.float32), np.clip(conf, 0, 1).astype(np.float32), uv.astype(np.float32)


def simulate_cues(
    gt,
    scene,
    rng: np.random.Generator,
    kp_cfg: Kp2dNoise = Kp2dNoise(),
    dyn_cfg: DynamicsNoise = DynamicsNoise(),
    vel_range: Optional[tuple[float, float]] = None,
    acc_range: Optional[tuple[float, float]] = None,
):
    """All cues for GT ``gt`` (:class:`~htd_refine.bench.retarget.GroundTruth`) seen by ``scene``.

    vel_range / acc_range: the reference PCE ranges (r_min, r_max) in m/s and m/s²; use the
        training pool's (:func:`reference_ranges`); None = this clip's GT (noise then scales with the clip).
    Returns ``(cues, truth)``: ``cues`` a :class:`htd_refine.cues.cues.Cues` (a dict with the same
    fields if that module is absent): ``kp2d (T,17,2) px``, ``kp2d_conf (T,17)``, ``vel (T,17,3) m/s``,
    ``acc (T,17,3) m/s²`` in the camera frame, NaN on invalid frames (vel frame 0, acc frames 0
    and T-1), ``fps``; ``truth`` a dict ``kp2d_gt``, ``vel_gt``, ``acc_gt``, ``vel_range``, ``acc_range``.
    """
    kp, conf, uv = simulate_kp2d(gt.coco17, scene.R_w2c, scene.t_w2c, scene.K, scene.image_size, gt.fps, rng, kp_cfg)
    coco_cam = world_to_camera(gt.coco17, scene.R_w2c, scene.t_w2c)
    vel_gt, acc_gt = camera_dynamics(coco_cam, gt.fps)
    vel_range = vel_range or pce_range(vel_gt)
    acc_range = acc_range or pce_range(acc_gt)
    va, vb, vp = fit_mixture_to_pce(dyn_cfg.vel_pce)
    aa, ab, ap = fit_mixture_to_pce(dyn_cfg.acc_pce)
    Wv, Wa = vel_range[1] - vel_range[0], acc_range[1] - acc_range[0]
    vel = vel_gt + _mixture_noise(rng, vel_gt.shape, va * Wv, vb * Wv, vp)
    acc = acc_gt + _mixture_noise(rng, acc_gt.shape, aa * Wa, ab * Wa, ap)
    fields = dict(kp2d=kp, kp2d_conf=conf, vel=vel.astype(np.float32), acc=acc.astype(np.float32))
    truth = dict(kp2d_gt=uv, vel_gt=vel_gt, acc_gt=acc_gt, vel_range=vel_range, acc_range=acc_range)
    meta = {"source": f"simulated cues:{gt.name}", "vel_range": list(vel_range), "acc_range": list(acc_range)}
    try:
        from ..cues.cues import Cues  # written by another helper
    except ImportError:  # pragma: no cover
        return {**fields, "fps": gt.fps, "meta": meta}, truth
    return Cues(**fields, fps=gt.fps, meta=meta), truth


def reference_ranges(gts: Sequence, scenes: Sequence) -> tuple[tuple[float, float], tuple[float, float]]:
    """PCE ranges (vel m/s, acc m/s²) pooled over a training set of (GT, scene) pairs."""
    vs, as_ = [], []
    for gt, sc in zip(gts, scenes):
        cc = world_to_camera(gt.coco17, sc.R_w2c, sc.t_w2c)
        v, a = camera_dynamics(cc, gt.fps)
        vs.append(v.ravel())
        as_.append(a.ravel())
    return pce_range(np.concatenate(vs)), pce_range(np.concatenate(as_))
