"""The two cues of the layout scale (:mod:`.scale`): the affine camera-space joints ``J_c(s) = a + s b``,
the windowed velocity terms and their residual, and the reprojection error about the 2D centroids."""
from __future__ import annotations

import numpy as np
import torch

from ..conventions import camera_centres, project, world_to_camera

MODES = ("layout", "camera")


def affine_camera_joints(
    joints_world: torch.Tensor,
    pelvis_world: torch.Tensor,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    mode: str = "layout",
) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, b) with camera-space joints ``J_c(s) = a + s b`` (T,J,3) after rescaling by s."""
    if mode not in MODES:
        raise ValueError(f"scale mode must be one of {MODES}, got {mode!r}")
    C = camera_centres(R_w2c, t_w2c)
    if mode == "layout":
        a = torch.einsum("tij,tnj->tni", R_w2c, joints_world - pelvis_world[:, None])
        b = torch.einsum("tij,tj->ti", R_w2c, pelvis_world - C)[:, None].expand_as(a)
    else:
        a = (
            world_to_camera(joints_world, R_w2c, R_w2c.new_zeros(t_w2c.shape))
            - torch.einsum("tij,j->ti", R_w2c, C[0])[:, None]
        )
        b = -torch.einsum("tij,tj->ti", R_w2c, C - C[0])[:, None].expand_as(a)
    return a, b


def _box(x: torch.Tensor, h: int) -> torch.Tensor:
    """Moving average over 2h+1 frames along dim 0, valid part only (T−2h frames)."""
    if h <= 0:
        return x
    c = torch.cumsum(torch.cat((x.new_zeros(1, *x.shape[1:]), x)), 0)
    return (c[2 * h + 1 :] - c[: -2 * h - 1]) / (2 * h + 1)


def _velocity_terms(
    joints_world, pelvis_world, R_w2c, t_w2c, vel_hat, fps, vel_conf, mode, window_s, centroid, smooth_s
):
    """Windowed displacements of the velocity estimate: ``(d_hat_vec, a_d, b_d, weight, n)`` or a reason (str).

    The cost of a scale s is ``Σ weight ‖a_d + s b_d − d_hat_vec‖²`` (:func:`velocity_cost`).
    """
    f64 = dict(dtype=torch.float64, device="cpu")
    Jw, p = joints_world.detach().to(**f64), pelvis_world.detach().to(**f64)
    R, t = R_w2c.detach().to(**f64), t_w2c.detach().to(**f64)
    V = vel_hat.detach().to(**f64).clone()
    V[0] = 0.0
    T = Jw.shape[0]
    w = int(max(1, min(round(window_s * fps), (T - 1) // 2)))
    if T < 3:
        return "too few frames"
    a, b = affine_camera_joints(Jw, p, R, t, mode)
    if centroid:
        # The body centroid carries the root motion that s scales; averaging the joints
        # cancels most of the initial pose jitter, which would otherwise inflate the
        # induced speeds (|D + noise| is biased upwards) and bias s low.
        a, b, V = a.mean(1, keepdim=True), b.mean(1, keepdim=True), V.mean(1, keepdim=True)
        if vel_conf is not None:
            vel_conf = vel_conf.mean(1, keepdim=True)
    # Windowed displacements: D^t = J_c^t − J_c^{t−w} (each in its own camera), t = w..T−1,
    # and the same from the predicted velocities, Σ_{k=t−w+1..t} V̂^k / fps.
    S = torch.cumsum(V / fps, dim=0)
    # Endpoints are averaged over ±h frames (the same linear filter on both sides keeps
    # exact cues exact), which divides the initial jitter in a and b by √(2h+1).
    h = int(max(0, min(round(smooth_s * fps), (T - 1 - w) // 2 - 1)))
    S, a, b = _box(S, h), _box(a, h), _box(b, h)
    d_hat_vec = S[w:] - S[:-w]  # (T−w−2h, J, 3)
    a_d, b_d = a[w:] - a[:-w], b[w:] - b[:-w]
    if vel_conf is None:
        weight = torch.ones_like(d_hat_vec[..., 0])
    else:
        c = vel_conf.detach().to(**f64).clone()
        c[0] = 0.0
        c = torch.nan_to_num(c)
        Sc = _box(torch.cumsum(c, 0), h)
        weight = (Sc[w:] - Sc[:-w]) / w
    d_hat_vec = torch.nan_to_num(d_hat_vec)
    n = int((weight > 0).sum())
    if n == 0:
        return "no confident velocity cues"
    return d_hat_vec, a_d, b_d, weight, n


def velocity_cost(terms, s: float) -> float:
    """Velocity residual (m²) of scale s, in the estimator's regression form (terms of :func:`_velocity_terms`).

    ``Σ w ‖b_d − (D̂ − a_d)/s‖² / Σ w``: the predicted root displacement brought back to the init's
    scale against the init's own. Its minimiser is the velocity estimate of :func:`.scale.estimate_scale`;
    the forward form ``‖a_d + s b_d − D̂‖²`` is biased towards small s by the init's jitter (it rose
    by 37 % at the right scale on a simulated ×0.8 SLAM layout).
    """
    d_hat_vec, a_d, b_d, weight, _ = terms
    return float((weight[..., None] * (b_d - (d_hat_vec - a_d) / s).square()).sum() / weight.sum().clamp_min(1e-12))


def reprojection_px(
    joints_world,
    pelvis_world,
    R_w2c,
    t_w2c,
    K,
    kp2d,
    kp2d_conf,
    s: float = 1.0,
    mode: str = "layout",
    min_conf: float = 0.3,
) -> float:
    """Median over frames of the confidence-weighted mean pixel distance to the keypoints after a rescale by s,
    each frame's 2D centroid offset removed.

    A layout rescale keeps every pelvis on its camera ray and changes the projected *size*; what it can
    fix is therefore measured about the centroids (a camera-space offset of the whole body, which no
    scale fixes, is the robust start's, :mod:`.robust_start`). Camera-space joints after the rescale
    are ``a + s b`` (:func:`affine_camera_joints`); frames with a joint less than 0.1 m deep are
    skipped. NaN without a usable frame.
    """
    f64 = dict(dtype=torch.float64, device="cpu")
    a, b = affine_camera_joints(
        joints_world.detach().to(**f64),
        pelvis_world.detach().to(**f64),
        R_w2c.detach().to(**f64),
        t_w2c.detach().to(**f64),
        mode,
    )
    Jc = (a + s * b).numpy()
    Km = np.asarray(K.detach().cpu().double().numpy() if torch.is_tensor(K) else K, np.float64)
    Km = np.broadcast_to(Km, (Jc.shape[0], 3, 3)) if Km.ndim == 2 else Km
    kp = np.asarray(kp2d.detach().cpu().numpy() if torch.is_tensor(kp2d) else kp2d, np.float64)
    conf = (
        np.ones(kp.shape[:2])
        if kp2d_conf is None
        else np.asarray(kp2d_conf.detach().cpu().numpy() if torch.is_tensor(kp2d_conf) else kp2d_conf, np.float64)
    )
    z = Jc[..., 2]
    uv = project(Jc, Km, 0.1, near="unit", full_k=True)
    ok = np.isfinite(kp).all(-1) & np.isfinite(conf) & (conf >= min_conf)
    w = np.where(ok, np.nan_to_num(conf), 0.0)
    ws = w.sum(1)
    good = (ws > 0) & (z > 0.1).all(1)
    if not good.any():
        return float("nan")
    kp0 = np.nan_to_num(kp)
    cu = (uv * w[..., None]).sum(1) / np.maximum(ws, 1e-9)[:, None]
    ck = (kp0 * w[..., None]).sum(1) / np.maximum(ws, 1e-9)[:, None]
    err = np.linalg.norm((uv - cu[:, None]) - (kp0 - ck[:, None]), axis=-1)
    return float(np.median((err * w).sum(1)[good] / ws[good]))
