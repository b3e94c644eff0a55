"""The Gauss–Newton system of the refinement energy, term by term: (E, g, Hb) at x for :mod:`.solver_lm`.

The banded layout and what each term adds are described in :mod:`.solver_lm`'s docstring; this module only
assembles them (E_V and E_A in camera space, E_K, E_jerk, E_reg and the camera-correction prior), chunk by chunk
of frames, the chunks in turn or in two halves (:mod:`.gn_halves`). ``prob`` is a :class:`.solver_lm.Problem`.
"""
from __future__ import annotations

from typing import Optional

import torch

from .band_sparse import groups_for
from .banded import add_jt, band_products, diag_products, scalar_band_products, stencil, zeros_buffer
from .energy import REF_FOCAL_PX
from .gn_halves import assemble
from .jacobian import point_jacobians, point_support

#: frames per chunk of the Jacobian / assembly pass (bounds the peak memory; ≈ 110 MB per 1,000 frames of float64)
CHUNK_FRAMES = 1000
MIN_DEPTH = 1e-3  # m, as htd_refine.conventions.project


def gn_system(prob, x: torch.Tensor, chunk: int = CHUNK_FRAMES, jacobian: str = "auto",
              matrix_dtype: Optional[torch.dtype] = None):
    """(E, g, Hb) at x: energy from the residuals (equals :meth:`Problem.energy`), g = JᵀWr (T,n)
    (half the gradient), Hb (T,4,n,n) with ``Hb[t,d] = H_{t,t+d}`` (zero past the end).

    E and g are computed in x's dtype; the matrix products (most of the cost) in
    ``matrix_dtype`` (default: x's). Frames are processed in chunks of ``chunk`` (peak memory);
    each term adds to E in the same order whatever the chunking.
    """
    mdt = matrix_dtype or x.dtype
    T, n = x.shape
    w, c = prob.weights, prob.cues
    g = x.new_zeros(T, n)
    Hb = zeros_buffer(prob, "_Hb", (T, 4, n, n), mdt, x.device)
    E = x.new_zeros(())
    use_v = c.vel is not None and bool(w.vel)
    use_a = c.acc is not None and bool(w.acc)
    use_k = c.kp2d is not None and bool(w.kp2d)
    use_j = bool(w.jerk)
    nb = prob.n_body
    sup = point_support(prob.body, prob.D, jacobian, x.device)  # A's zero structure (None: dense products)

    def add(s, e, E, g, Hb):
        f = min(T, e + 3)  # residuals starting in [s, e) reach up to frame e+2
        P, A = point_jacobians(prob.body, x[s:f, :nb], prob.D, prob.betas, jacobian)
        if n > nb:  # camera columns: no world point depends on them
            A = torch.cat((A, A.new_zeros(*A.shape[:-1], n - nb)), -1)
        if use_v or use_a or use_k:
            Xc, C = _camera_points(prob, x, s, f, P, A)
        if use_v or use_a:
            E = _camera_differences(prob, x, E, g, Hb, s, e, Xc, C, use_v, use_a, support=sup)
        if use_k:
            E = _keypoint_term(prob, x, E, g, Hb, s, e, Xc, C, support=sup)
        if use_j and T > 3:
            E = _jerk_term(prob, x, E, g, Hb, s, e, P, A, support=sup)
        if prob.contact is not None:
            from .energy_contact import add_contact_system

            E = add_contact_system(prob.contact, x, E, g, Hb, s, e, P, A, prob.fps)
        return E

    E = assemble(T, chunk, add, E, g, Hb)  # the chunks in turn, or two halves in two threads (gn_halves)
    return _priors(prob, x, E, g, Hb)


def _camera_points(prob, x: torch.Tensor, s: int, f: int, P: torch.Tensor, A: torch.Tensor):
    """COCO-17 in camera t (Xc (F,17,3), m) and their Jacobians C (F,17,3,n) for frames s..f−1."""
    n, nb = x.shape[1], prob.n_body
    R, tt = prob.R_w2c[s:f], prob.t_eff(x)[s:f]
    Xc = torch.einsum("tij,tnj->tni", R, P[:, :17]) + tt[:, None]
    C = torch.einsum("tij,tnjk->tnik", R, A[:, :17])  # (F,17,3,n)
    if n > nb:  # ∂(R P + t + ε)/∂ε = I
        C[..., nb:nb + 3] = torch.eye(3, dtype=x.dtype, device=x.device)
    return Xc, C


def _camera_differences(prob, x, E, g, Hb, s: int, e: int, Xc, C, use_v: bool, use_a: bool, support=None):
    """E_V and E_A (camera-space velocity / acceleration of COCO-17) of the chunk's residuals; returns E."""
    T, n = x.shape
    w, c = prob.weights, prob.cues
    F = Xc.shape[0]
    Y = Xc.reshape(F, 51)
    M = x.new_zeros(F, 4, 51)
    adj = x.new_zeros(F, 51)
    if use_v:  # residual u = 1..T−1 on frames (u−1, u); local starts s..e−1 (≤ T−2)
        u_hi = min(e, T - 1)
        if u_hi > s:
            fps = prob.fps
            res = (Y[1:u_hi - s + 1] - Y[:u_hi - s]) * fps - c.vel[s + 1:u_hi + 1].reshape(-1, 51)
            cw = None if c.vel_conf is None else c.vel_conf[s + 1:u_hi + 1].repeat_interleave(3, -1)
            wt = (w.vel / (T - 1)) * (torch.ones_like(res) if cw is None else cw)
            E = E + stencil(M, adj, 0, (-fps, fps), wt, res)
    if use_a:  # residual u = 1..T−2 on frames (u−1, u, u+1); starts s..min(e, T−2)−1
        u_hi = min(e, T - 2)
        if u_hi > s:
            f2 = prob.fps ** 2
            U = u_hi - s
            res = (Y[2:U + 2] - 2 * Y[1:U + 1] + Y[:U]) * f2 - c.acc[s + 1:u_hi + 1].reshape(-1, 51)
            cw = None if c.acc_conf is None else c.acc_conf[s + 1:u_hi + 1].repeat_interleave(3, -1)
            wt = (w.acc / (T - 2)) * (torch.ones_like(res) if cw is None else cw)
            E = E + stencil(M, adj, 0, (f2, -2 * f2, f2), wt, res)
    Cf = C.reshape(F, 51, n)
    band_products(Hb, s, Cf, M, 3, groups=groups_for(support, range(17), 3, n))
    add_jt(g, s, Cf, adj)
    return E


def _keypoint_term(prob, x, E, g, Hb, s: int, e: int, Xc, C, support=None):
    """E_K (reprojection of COCO-17, f_ref / f_t scaled px) of frames s..e−1; returns E."""
    T, n = x.shape
    w, c = prob.weights, prob.cues
    dt, dev = x.dtype, x.device
    K = prob.K.expand(T, 3, 3) if prob.K.dim() == 2 else prob.K
    Fk = e - s
    Z = Xc[:Fk, :, 2]
    z = Z.clamp(min=MIN_DEPTH)
    live = (Z >= MIN_DEPTH).to(dt)
    fx, fy, cx, cy = K[s:e, 0, 0, None], K[s:e, 1, 1, None], K[s:e, 0, 2, None], K[s:e, 1, 2, None]
    sc = (REF_FOCAL_PX / (0.5 * (K[s:e, 0, 0] + K[s:e, 1, 1])))[:, None]
    X, Yy = Xc[:Fk, :, 0], Xc[:Fk, :, 1]
    res = torch.stack(((X / z * fx + cx - c.kp2d[s:e, :, 0]) * sc, (Yy / z * fy + cy - c.kp2d[s:e, :, 1]) * sc), -1)
    dpi = x.new_zeros(Fk, 17, 2, 3)
    dpi[:, :, 0, 0] = fx / z * sc
    dpi[:, :, 0, 2] = -fx * X / z**2 * sc * live
    dpi[:, :, 1, 1] = fy / z * sc
    dpi[:, :, 1, 2] = -fy * Yy / z**2 * sc * live
    Pi = (dpi @ C[:Fk]).reshape(Fk, 34, n)
    cw = None if c.kp2d_conf is None else c.kp2d_conf[s:e].repeat_interleave(2, -1)
    wt = (w.kp2d / T) * (torch.ones(Fk, 34, dtype=dt, device=dev) if cw is None else cw)
    r2 = res.reshape(Fk, 34)
    E = E + (wt * r2 * r2).sum()
    add_jt(g, s, Pi, wt * r2)
    diag_products(Hb, s, Pi, wt, groups=groups_for(support, range(17), 2, n))
    return E


def _rows(X: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``X[:, idx]`` (points on dim 1); a view where idx is a run of consecutive points (the default jerk set,
    the skeleton joints and feet): the same values without copying 50 MB of Jacobian per 1,000 frames."""
    i0, k = int(idx[0]), idx.numel()
    if bool((idx == torch.arange(i0, i0 + k, device=idx.device)).all()):
        return X[:, i0:i0 + k]
    return X[:, idx]


def _jerk_term(prob, x, E, g, Hb, s: int, e: int, P, A, support=None):
    """E_jerk (third difference of the world points) of residuals u = s..min(e, T−3)−1 on frames u..u+3; returns E."""
    T, n = x.shape
    F = P.shape[0]
    idx = prob.jerk_index(P.shape[1] - 21)
    B, Yj = _rows(A, idx).reshape(F, -1, n), _rows(P, idx).reshape(F, -1)
    u_hi = min(e, T - 3)
    if u_hi > s:
        U = u_hi - s
        res = Yj[3:U + 3] - 3 * Yj[2:U + 2] + 3 * Yj[1:U + 1] - Yj[:U]
        M = x.new_zeros(F, 4, 1)
        adj = x.new_zeros(F, Yj.shape[1])
        wt = x.new_full((U, 1), prob.weights.jerk / (T - 3))
        E = E + stencil(M, adj, 0, (-1.0, 3.0, -3.0, 1.0), wt, res)
        scalar_band_products(Hb, s, B, M, groups=groups_for(support, idx.tolist(), 3, n, extra=False))
        add_jt(g, s, B, adj)
    return E


def _priors(prob, x, E, g, Hb):
    """E_reg (the pull to x_init) and the camera-correction prior, which make H positive definite; (E, g, Hb)."""
    T = x.shape[0]
    n, nb = x.shape[1], prob.n_body
    mdt, dt, dev = Hb.dtype, x.dtype, x.device
    w = prob.weights
    if w.reg:
        wr = w.reg / T
        dx = x[:, :nb] - prob.x_init[:, :nb]
        if prob.reg_cols is None:
            E = E + wr * (dx * dx).sum()
            g[:, :nb] += wr * dx
            Hb[:, 0, :nb, :nb] += wr * torch.eye(nb, dtype=mdt, device=dev)
        else:  # per-column factors (issue 21 round 11's trial, :mod:`.reg_target`)
            wv = wr * prob.reg_cols.to(dt)
            E, g[:, :nb] = E + (wv * dx * dx).sum(), g[:, :nb] + wv * dx
            Hb[:, 0, :nb, :nb] += torch.diag(wv).to(mdt)
    if n > nb:  # camera-correction prior (ε's centre is zero)
        wc = prob.cam_weights().to(dt) / T
        eps = x[:, nb:]
        E = E + (wc * eps * eps).sum()
        g[:, nb:] += wc * eps
        Hb[:, 0, nb:, nb:] += torch.diag(wc).to(mdt)
    return E, g, Hb


__all__ = ["CHUNK_FRAMES", "MIN_DEPTH", "gn_system"]
