"""Smoothing baselines people use instead of refinement, and a small hyper-parameter tuner.

* :func:`gaussian_traj_filter`: TRAM's trajectory filter — a Gaussian (σ = 3 frames) on the
  root translation only; the pose and orientation are left untouched.
* Savitzky–Golay and One-Euro filters on world joints (``*_joints``, (T,J,3) → (T,J,3)) and on
  parameters (``*_params``, MotionSequence → MotionSequence): translation component-wise and
  every rotation as a unit quaternion made sign-continuous over time (hemisphere fix), filtered
  component-wise and renormalised.
* :func:`tune_filters`: picks each filter's hyper-parameters on *training* pairs by a grid.
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from ..sequence import MotionSequence

# ---------------------------------------------------------------------------------------
# rotation helpers
# ---------------------------------------------------------------------------------------


def rotvec_to_quat_continuous(rv: np.ndarray) -> np.ndarray:
    """Axis-angle (T,...,3) → quaternions (T,...,4) (x,y,z,w) with q_t·q_{t-1} ≥ 0 along time (hemisphere fix)."""
    shape = rv.shape[:-1]
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(*shape, 4)
    for t in range(1, q.shape[0]):
        flip = (q[t] * q[t - 1]).sum(-1) < 0
        q[t][flip] *= -1
    return q


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    shape = q.shape[:-1]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True).clip(1e-12)
    return Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(*shape, 3)


def smooth_rotvecs(rv: np.ndarray, fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Apply a time filter ``fn`` (acts on axis 0) to rotations given as axis-angle (T,...,3)."""
    return quat_to_rotvec(fn(rotvec_to_quat_continuous(rv)))


# ---------------------------------------------------------------------------------------
# TRAM's trajectory filter
# ---------------------------------------------------------------------------------------


def gaussian_traj_filter(seq: MotionSequence, sigma: float = 3.0) -> MotionSequence:
    """Gaussian filter (σ frames, edges 'nearest') of the world root translation only.

    Filtering ``transl`` is filtering the pelvis path (pelvis = transl + rest pelvis).
    """
    tr = gaussian_filter1d(np.asarray(seq.transl, np.float64), sigma, axis=0, mode="nearest")
    return seq.replace(transl=tr.astype(seq.transl.dtype), meta={**seq.meta, "filter": f"gaussian_traj(sigma={sigma})"})


# ---------------------------------------------------------------------------------------
# Savitzky–Golay
# ---------------------------------------------------------------------------------------


def _savgol(x: np.ndarray, window: int, polyorder: int) -> np.ndarray:
    T = x.shape[0]
    window = int(window) | 1  # odd
    if window > T:
        window = T if T % 2 else T - 1
    if window <= polyorder:
        return x.copy()
    return savgol_filter(x, window, polyorder, axis=0, mode="interp")


def savgol_joints(joints: np.ndarray, window: int = 9, polyorder: int = 2) -> np.ndarray:
    """Savitzky–Golay along time on (T,J,3) joints (window frames, odd; exact on polynomials ≤ polyorder)."""
    return _savgol(np.asarray(joints, np.float64), window, polyorder)


def savgol_params(seq: MotionSequence, window: int = 9, polyorder: int = 2) -> MotionSequence:
    """Savitzky–Golay on translation and on all rotations (quaternions, hemisphere-fixed)."""
    f = lambda x: _savgol(x, window, polyorder)  # noqa: E731
    return _filter_params(seq, f, f"savgol(window={window}, polyorder={polyorder})")


# ---------------------------------------------------------------------------------------
# One-Euro (Casiez et al. 2012), vectorised over components, offline over a sequence
# ---------------------------------------------------------------------------------------


def _alpha(cutoff, fps):
    tau = 1.0 / (2 * np.pi * cutoff)
    return 1.0 / (1.0 + tau * fps)


def one_euro(
    x: np.ndarray, fps: float, min_cutoff: float = 1.0, beta: float = 0.0, d_cutoff: float = 1.0
) -> np.ndarray:
    """One-Euro filter along axis 0 (causal). min_cutoff Hz, beta s/m (speed coefficient), d_cutoff Hz."""
    x = np.asarray(x, np.float64)
    out = np.empty_like(x)
    out[0] = x[0]
    dx = np.zeros_like(x[0])
    a_d = _alpha(d_cutoff, fps)
    for t in range(1, x.shape[0]):
        dx = dx + a_d * ((x[t] - out[t - 1]) * fps - dx)
        cutoff = min_cutoff + beta * np.abs(dx)
        a = _alpha(cutoff, fps)
        out[t] = out[t - 1] + a * (x[t] - out[t - 1])
    return out


def one_euro_joints(
    joints: np.ndarray, fps: float, min_cutoff: float = 1.0, beta: float = 0.0, d_cutoff: float = 1.0
) -> np.ndarray:
    """One-Euro on (T,J,3) world joints (metres); returns filtered joints."""
    return one_euro(joints, fps, min_cutoff, beta, d_cutoff)


def one_euro_params(
    seq: MotionSequence, min_cutoff: float = 1.0, beta: float = 0.0, d_cutoff: float = 1.0
) -> MotionSequence:
    f = lambda x: one_euro(x, seq.fps, min_cutoff, beta, d_cutoff)  # noqa: E731
    return _filter_params(seq, f, f"one_euro(min_cutoff={min_cutoff}, beta={beta}, d_cutoff={d_cutoff})")


def _filter_params(seq: MotionSequence, fn, tag: str) -> MotionSequence:
    T = seq.num_frames
    tr = fn(np.asarray(seq.transl, np.float64))
    rots = np.concatenate(
        (np.asarray(seq.global_orient, np.float64)[:, None], np.asarray(seq.body_pose, np.float64).reshape(T, -1, 3)), 1
    )
    rots = smooth_rotvecs(rots, fn)
    dt = seq.transl.dtype
    return seq.replace(
        transl=tr.astype(dt),
        global_orient=rots[:, 0].astype(dt),
        body_pose=rots[:, 1:].reshape(T, -1).astype(dt),
        meta={**seq.meta, "filter": tag},
    )


# ---------------------------------------------------------------------------------------
# tuning
# ---------------------------------------------------------------------------------------

DEFAULT_GRIDS: dict[str, list[dict]] = {
    "gaussian_traj": [{"sigma": s} for s in (1.0, 2.0, 3.0, 5.0, 8.0)],
    "savgol_joints": [{"window": w, "polyorder": p} for w in (5, 9, 15, 21, 31) for p in (2, 3)],
    "one_euro_joints": [{"min_cutoff": c, "beta": b} for c in (0.5, 1.0, 2.0, 4.0) for b in (0.0, 0.5, 2.0)],
    "savgol_params": [{"window": w, "polyorder": p} for w in (5, 9, 15, 21) for p in (2, 3)],
    "one_euro_params": [{"min_cutoff": c, "beta": b} for c in (0.5, 1.0, 2.0, 4.0) for b in (0.0, 0.5)],
}


def objective(m: dict, m_raw: dict, jitter_weight: float = 0.1, wa_tolerance: float = 1.05) -> float:
    """Tuning objective: ``MPJAE [m/s²] + jitter_weight · Jitter [10 m/s³]``, +inf if WA-MPJPE > wa_tolerance × raw."""
    if m["wa_mpjpe"] > wa_tolerance * m_raw["wa_mpjpe"]:
        return float("inf")
    return m["mpjae"] + jitter_weight * m["jitter"]


def tune_filters(
    train_pairs: Sequence,
    body=None,
    grids: Optional[dict] = None,
    jitter_weight: float = 0.1,
    wa_tolerance: float = 1.05,
) -> dict:
    """Grid-search each filter's hyper-parameters on training pairs; never pass test clips here.

    train_pairs: iterable of ``(pred: MotionSequence, gt)`` with ``gt`` a
        :class:`~htd_refine.bench.retarget.GroundTruth` (or anything with ``joints``, ``feet``)
        seen by the same camera as ``pred`` (pred's ``R_w2c``/``t_w2c`` are used for both).
    Returns ``{filter name: {"params": best params, "objective": value, "raw_objective": value}}``,
    the objective of :func:`objective` averaged over pairs.
    """
    from ..metrics import compute_motion_metrics

    if body is None:
        from ..body.skeleton import SkeletonBody

        body = SkeletonBody(family=train_pairs[0][0].family)
    grids = grids or DEFAULT_GRIDS
    pairs = list(train_pairs)

    def fk(seq):
        import torch

        d = seq.torch()
        with torch.no_grad():
            out = body(d["global_orient"], d["body_pose"], d["transl"], d["betas"])
        return out.joints.double().numpy(), out.feet.double().numpy()

    prepared = []
    for pred, gt in pairs:
        j, f = fk(pred)
        g = {"joints_world": gt.joints, "feet_world": gt.feet, "R_w2c": pred.R_w2c, "t_w2c": pred.t_w2c}
        prepared.append((pred, j, f, g))

    def metrics_for(pred_j, pred_f, pred, g):
        p = {"joints_world": pred_j, "feet_world": pred_f, "R_w2c": pred.R_w2c, "t_w2c": pred.t_w2c}
        return compute_motion_metrics(p, g, fps=pred.fps)

    raw = [metrics_for(j, f, p, g) for p, j, f, g in prepared]
    result = {}
    for name, grid in grids.items():
        best = (float("inf"), None)
        for params in grid:
            vals = []
            for (p, j, f, g), m_raw in zip(prepared, raw):
                if name == "gaussian_traj":
                    jj, ff = fk(gaussian_traj_filter(p, **params))
                elif name == "savgol_params":
                    jj, ff = fk(savgol_params(p, **params))
                elif name == "one_euro_params":
                    jj, ff = fk(one_euro_params(p, **params))
                elif name == "savgol_joints":
                    jj, ff = savgol_joints(j, **params), savgol_joints(f, **params)
                elif name == "one_euro_joints":
                    jj, ff = one_euro_joints(j, p.fps, **params), one_euro_joints(f, p.fps, **params)
                else:
                    raise ValueError(f"unknown filter {name!r}")
                vals.append(objective(metrics_for(jj, ff, p, g), m_raw, jitter_weight, wa_tolerance))
            v = float(np.mean(vals))
            if v < best[0]:
                best = (v, params)
        raw_obj = float(np.mean([objective(m, m, jitter_weight, wa_tolerance) for m in raw]))
        result[name] = {
            "params": best[1] if best[1] is not None else {},
            "objective": best[0],
            "raw_objective": raw_obj,
        }
    return result
