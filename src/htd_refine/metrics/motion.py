"""World- and camera-space 3D motion metrics (paper Sec. 4, GVHMR conventions).

Frames: world is y-up and gravity aligned, camera is OpenCV (x right, y down,
z forward). Units: inputs in metres, ``fps`` in frames per second. Arrays are
(T, J, 3). Every metric accepts ``per_frame``: when True the per-frame (or
per-sample) values are returned so that several sequences can be pooled with
:func:`htd_refine.metrics.aggregate.aggregate` (concatenate, then mean);
NaN entries mean "no value here" and are skipped by the aggregation.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..conventions import world_to_camera
from .alignment import align, apply_similarity, umeyama

__all__ = [
    "to_camera",
    "jitter",
    "foot_sliding",
    "mpjve",
    "mpjae",
    "mpjpe",
    "wa_mpjpe",
    "w_mpjpe",
    "rte",
    "pa_mpjpe",
]

# Jitter is reported in units of 10 m/s^3 (GVHMR's table convention).
JITTER_UNIT = 10.0
# GT foot points moving less than this between two frames are "in contact".
CONTACT_THRESHOLD_M = 0.01
# Chunk length (frames) of the world-frame MPJPE evaluation.
WORLD_CHUNK = 100
M_TO_MM = 1000.0


def _as_points(x: np.ndarray, name: str, min_frames: int = 1) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"{name} must be shaped (T, J, 3), got {x.shape}")
    if x.shape[0] < min_frames:
        raise ValueError(f"{name} needs at least {min_frames} frames, got {x.shape[0]}")
    return x


def _pair(pred, gt, min_frames: int = 1) -> tuple[np.ndarray, np.ndarray]:
    pred = _as_points(pred, "pred", min_frames)
    gt = _as_points(gt, "gt", min_frames)
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} must have the same shape")
    return pred, gt


def _reduce(values: np.ndarray, per_frame: bool):
    if per_frame:
        return values
    if values.size == 0 or np.all(np.isnan(values)):
        return float("nan")
    return float(np.nanmean(values))


def to_camera(points_world: np.ndarray, R_w2c: np.ndarray, t_w2c: np.ndarray) -> np.ndarray:
    """World points (T, J, 3) to camera frame: ``X_cam = R_w2c @ X_world + t_w2c``.

    Args:
        points_world: (T, J, 3) metres, world frame.
        R_w2c: (T, 3, 3) world-to-camera rotations.
        t_w2c: (T, 3) world-to-camera translations, metres.
    """
    pts = np.asarray(points_world, dtype=np.float64)
    R = np.asarray(R_w2c, dtype=np.float64)
    t = np.asarray(t_w2c, dtype=np.float64)
    return world_to_camera(pts, R, t)


def jitter(joints: np.ndarray, fps: float = 30.0, per_frame: bool = False):
    """Jitter of predicted joints, in units of 10 m/s^3 (GVHMR convention).

    Third finite difference ``(J[t+3] - 3J[t+2] + 3J[t+1] - J[t]) * fps^3``,
    its L2 norm per joint, mean over joints, then over frames, divided by 10.
    Computed on the prediction alone (no GT), normally in the world frame.

    Args:
        joints: (T, J, 3) metres, T >= 4.
        fps: frames per second.
        per_frame: return the (T-3,) per-frame values (already divided by 10).

    Returns:
        float (10 m/s^3), or (T-3,) array when ``per_frame``.
    """
    j = _as_points(joints, "joints", min_frames=4)
    jerk = (j[3:] - 3.0 * j[2:-1] + 3.0 * j[1:-2] - j[:-3]) * fps**3
    values = np.linalg.norm(jerk, axis=-1).mean(axis=-1) / JITTER_UNIT
    return _reduce(values, per_frame)


def foot_sliding(
    pred_feet: np.ndarray,
    gt_feet: np.ndarray,
    threshold: float = CONTACT_THRESHOLD_M,
    per_frame: bool = False,
):
    """Foot sliding (FS) in millimetres.

    A (frame, point) pair is in contact when the GT point moves less than
    ``threshold`` metres between frames t and t+1; FS is the mean
    displacement of the predicted point over those pairs, times 1000.

    Args:
        pred_feet, gt_feet: (T, P, 3) foot points in metres, world frame
            (P = 4: left toe, left heel, right toe, right heel).
        threshold: GT contact threshold in metres per frame (default 0.01).
        per_frame: return a (T-1, P) array in mm holding the predicted
            displacement where GT is in contact and NaN elsewhere, so that
            pooling with ``aggregate`` gives the mean over all contact pairs.

    Returns:
        float (mm; NaN if there is no contact at all), or (T-1, P) array.
    """
    pred, gt = _pair(pred_feet, gt_feet, min_frames=2)
    gt_step = np.linalg.norm(np.diff(gt, axis=0), axis=-1)
    pred_step = np.linalg.norm(np.diff(pred, axis=0), axis=-1) * M_TO_MM
    values = np.where(gt_step < threshold, pred_step, np.nan)
    return _reduce(values, per_frame)


def _joint_error(diff: np.ndarray, squared: bool) -> np.ndarray:
    norm = np.linalg.norm(diff, axis=-1)
    return (norm**2 if squared else norm).mean(axis=-1)


def mpjve(pred: np.ndarray, gt: np.ndarray, fps: float = 30.0, squared: bool = False, per_frame: bool = False):
    """Mean per-joint velocity error (MPJVE), m/s (or m^2/s^2 if ``squared``).

    ``V^t = (J^t - J^{t-1}) * fps`` for t = 2..T (paper eq. 9). Default: plain
    L2 norm of ``V_pred - V_gt`` averaged over joints and frames (GVHMR's
    accel-error convention); ``squared=True`` gives the paper's squared norm.
    Intended for camera-frame joints (see :func:`to_camera`).

    Args:
        pred, gt: (T, J, 3) metres, same frame, T >= 2.
        fps: frames per second.
        squared: use ``||.||^2`` instead of ``||.||``.
        per_frame: return the (T-1,) per-frame values.
    """
    pred, gt = _pair(pred, gt, min_frames=2)
    dv = np.diff(pred - gt, axis=0) * fps
    return _reduce(_joint_error(dv, squared), per_frame)


def mpjae(pred: np.ndarray, gt: np.ndarray, fps: float = 30.0, squared: bool = False, per_frame: bool = False):
    """Mean per-joint acceleration error (MPJAE), m/s^2 (or m^2/s^4 if ``squared``).

    ``A^t = (J^{t+1} - 2J^t + J^{t-1}) * fps^2`` for t = 2..T-1 (paper eq. 10).
    Norm convention as in :func:`mpjve`. Intended for camera-frame joints.

    Args:
        pred, gt: (T, J, 3) metres, same frame, T >= 3.
        fps: frames per second.
        squared: use ``||.||^2`` instead of ``||.||``.
        per_frame: return the (T-2,) per-frame values.
    """
    pred, gt = _pair(pred, gt, min_frames=3)
    e = pred - gt  # differences are linear, so difference the error directly
    da = (e[2:] - 2.0 * e[1:-1] + e[:-2]) * fps**2
    return _reduce(_joint_error(da, squared), per_frame)


def mpjpe(pred: np.ndarray, gt: np.ndarray, per_frame: bool = False):
    """Plain MPJPE in millimetres, no alignment.

    Args:
        pred, gt: (T, J, 3) metres, same frame.
        per_frame: return the (T,) per-frame mean joint errors.
    """
    pred, gt = _pair(pred, gt)
    values = np.linalg.norm(pred - gt, axis=-1).mean(axis=-1) * M_TO_MM
    return _reduce(values, per_frame)


def _chunked_world_error(pred: np.ndarray, gt: np.ndarray, chunk: int, fit_frames: int | None) -> np.ndarray:
    pred, gt = _pair(pred, gt)
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    out = np.empty(pred.shape[0])
    for start in range(0, pred.shape[0], chunk):
        p = pred[start : start + chunk]
        g = gt[start : start + chunk]
        n_fit = len(p) if fit_frames is None else min(fit_frames, len(p))
        # One similarity for the chunk, fitted on the pooled joints of n_fit frames.
        sim = umeyama(p[:n_fit].reshape(-1, 3), g[:n_fit].reshape(-1, 3), with_scale=True)
        p_aligned = apply_similarity(p.reshape(-1, 3), sim).reshape(p.shape)
        out[start : start + len(p)] = np.linalg.norm(p_aligned - g, axis=-1).mean(axis=-1)
    return out * M_TO_MM


def wa_mpjpe(pred: np.ndarray, gt: np.ndarray, chunk: int = WORLD_CHUNK, per_frame: bool = False):
    """World-aligned MPJPE (WA-MPJPE), millimetres.

    The sequence is cut into chunks of ``chunk`` frames (``range(0, T, chunk)``,
    last partial chunk kept); per chunk one Umeyama similarity (with scale) is
    fitted on all joints of all its frames, pred onto GT, and applied to the
    whole chunk. Works for any J (SMPL 24, or the 22 body joints when only 22
    exist).

    Args:
        pred, gt: (T, J, 3) metres, world frame.
        chunk: chunk length in frames (100 in the paper).
        per_frame: return the (T,) per-frame mean joint errors.
    """
    return _reduce(_chunked_world_error(pred, gt, chunk, fit_frames=None), per_frame)


def w_mpjpe(
    pred: np.ndarray,
    gt: np.ndarray,
    chunk: int = WORLD_CHUNK,
    fit_frames: int = 2,
    per_frame: bool = False,
):
    """World MPJPE (W-MPJPE), millimetres.

    As :func:`wa_mpjpe` but the similarity is fitted on the joints of the
    first ``fit_frames`` (2) frames of each chunk only, then applied to the
    whole chunk, so drift within the chunk is penalised.

    Args:
        pred, gt: (T, J, 3) metres, world frame.
        chunk: chunk length in frames (100 in the paper).
        fit_frames: number of leading frames per chunk used for the fit.
        per_frame: return the (T,) per-frame mean joint errors.
    """
    if fit_frames < 1:
        raise ValueError(f"fit_frames must be >= 1, got {fit_frames}")
    return _reduce(_chunked_world_error(pred, gt, chunk, fit_frames=fit_frames), per_frame)


def rte(pred: np.ndarray, gt: np.ndarray, root_index: int = 0, per_frame: bool = False):
    """Root translation error (RTE), percent of the GT path length.

    The predicted root trajectory (joint ``root_index``) is rigidly aligned
    (Umeyama without scale) onto the GT root trajectory over the whole
    sequence; the per-frame root error is divided by the GT path length
    ``sum_t ||root[t+1] - root[t]||`` and multiplied by 100.

    Args:
        pred, gt: (T, J, 3) joints (or (T, 3) root positions), metres, world frame.
        root_index: root joint index (0 = pelvis in SMPL order).
        per_frame: return the (T,) per-frame values (percent).

    Returns:
        float percent (NaN when the GT root does not move), or (T,) array.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.ndim == 2:
        pred, gt = pred[:, None], gt[:, None]
    pred, gt = _pair(pred, gt)
    p_root, g_root = pred[:, root_index], gt[:, root_index]
    p_aligned = align(p_root, g_root, with_scale=False)
    path = np.linalg.norm(np.diff(g_root, axis=0), axis=-1).sum()
    err = np.linalg.norm(p_aligned - g_root, axis=-1)
    values = err / path * 100.0 if path > 0 else np.full(len(err), np.nan)
    return _reduce(values, per_frame)


def pa_mpjpe(
    pred: np.ndarray,
    gt: np.ndarray,
    hip_indices: Sequence[int] = (1, 2),
    per_frame: bool = False,
):
    """Procrustes-aligned MPJPE (PA-MPJPE), millimetres, camera frame.

    Both sides are first centred on the mean of their two hips
    (``hip_indices``; (1, 2) in SMPL order, (11, 12) in COCO-17), then each
    frame's prediction is aligned onto GT with a similarity Procrustes fit.

    Args:
        pred, gt: (T, J, 3) metres, camera frame.
        hip_indices: indices of the left and right hip joints.
        per_frame: return the (T,) per-frame values.
    """
    pred, gt = _pair(pred, gt)
    hips = list(hip_indices)
    pred = pred - pred[:, hips].mean(axis=1, keepdims=True)
    gt = gt - gt[:, hips].mean(axis=1, keepdims=True)
    p_aligned = align(pred, gt, with_scale=True)  # batched: one fit per frame
    values = np.linalg.norm(p_aligned - gt, axis=-1).mean(axis=-1) * M_TO_MM
    return _reduce(values, per_frame)
