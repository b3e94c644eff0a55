"""A converged solver for the refinement energy: banded Gauss–Newton with Levenberg–Marquardt damping.

Why it is fast. Every term of :func:`~htd_refine.optim.energy.total_energy` is a sum of squared
residuals that depend on one frame's points (E_K, E_reg) or on a short window of frames
(E_V: 2, E_A: 3, E_jerk: 4), and frame t's points depend only on frame t's parameters
``x_t = [θ_t, Γ_t, τ_t]`` (n = D + 6 = 75 for a 69-wide ``body_pose``). So with the per-frame
point Jacobians ``A_t = ∂P_t/∂x_t`` (:mod:`htd_refine.optim.jacobian`) the Gauss–Newton matrix
``H = JᵀWJ`` is block-banded, n×n blocks with a block half-bandwidth of 3:

* camera terms (E_V, E_A): rows ``C_t = R_t A_t`` (COCO-17 in camera t),
  ``H_{t,t+d} += C_tᵀ diag(m_{t,d}) C_{t+d}`` with the per-joint weights ``m`` summed over the
  finite-difference stencils that cover frames t and t+d (confidences included);
* E_K: ``H_tt += Π_tᵀ diag(w) Π_t`` with ``Π_t = ∂π/∂X_c · C_t`` (f_ref / f_t scaled);
* E_jerk: ``H_{t,t+d} += m_{t,d} B_tᵀ B_{t+d}``, B_t the world Jacobian of the jerk points;
* E_reg: ``H_tt += λ_reg / T · I``, which makes H positive definite whatever the cues.

The system ``(H + μI) δ = −g`` (g = JᵀWr, half the energy gradient) is assembled in float64 and
solved with a banded Cholesky: LAPACK's ``pbtrf`` via :func:`scipy.linalg.cholesky_banded` on
the CPU, or a block-tridiagonal Cholesky in torch (3-frame super-blocks) on any device.
Cost per iteration ∝ T: Jacobians, assembly ≈ T·n²·(rows·offsets), factorisation ≈ T·n·(4n)².

Damping (Nielsen's rule): μ starts at ``mu0 · mean(diag H)``; a step is accepted only if the
true energy (:func:`total_energy` through the body, not the model) goes down; the gain ratio
ρ = actual / predicted decrease sets ``μ ← μ·max(1/3, 1 − (2ρ − 1)³)`` after a success and
``μ ← μ·ν, ν ← 2ν`` after a failure. Stop when an accepted step lowers the energy by less than
``ftol`` (relative), when ``‖∇E‖∞ < gtol``, or after ``max_iters`` Jacobian evaluations.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Optional

import numpy as np
import torch

from ..core.progress import Progress
from .energy import REF_FOCAL_PX, CueTensors, EnergyWeights, total_energy
from .jacobian import point_jacobians

#: frames per chunk of the Jacobian / assembly pass (bounds the peak memory; ≈ 110 MB per
#: 1,000 frames of float64 Jacobians)
CHUNK_FRAMES = 1000
MIN_DEPTH = 1e-3  # m, as htd_refine.conventions.project


@dataclass
class LMSettings:
    """Stopping and damping of :func:`lm_solve` (see the module docstring)."""

    max_iters: int = 25  # full (Jacobian + factorisation) iterations
    ftol: float = 1e-6  # stop when an accepted step lowers E by less than this fraction
    gtol: float = 1e-7  # stop when max |∂E/∂x| is below this
    mu0: float = 1e-5  # initial damping, relative to mean(diag H)
    max_rejects: int = 12  # consecutive rejected steps before giving up
    chord_steps: int = 4  # steps reusing a factorisation after each full iteration (0 = plain LM)
    chord_below: float = 0.5  # ... only once a full step lowered E by less than this fraction
    #: "blocktri" (default): block-tridiagonal Cholesky in torch, any device, torch's threads;
    #: "banded": LAPACK pbtrf through SciPy (CPU; uses OpenBLAS's own thread count)
    linear_solver: str = "blocktri"
    jacobian: str = "auto"  # "auto", "analytic" (SkeletonBody), "func" (torch.func)
    #: precision of the Gauss–Newton matrix and its factorisation; the residuals, the gradient
    #: and every energy that decides a step are float64 whatever this is
    matrix_dtype: str = "float32"
    #: intra-op threads while solving (None: torch's setting); 1 because the solve is many small
    #: ops in sequence, which more threads slow down on a shared CPU (see :class:`_one_thread`)
    threads: Optional[int] = 1

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Problem:
    """The energy of :func:`~htd_refine.optim.refine.refine` over flat per-frame parameters.

    x (T, n) = ``[body_pose (D), global_orient (3), transl (3)]`` in world space; all tensors
    float64 on one device. ``jerk`` selects the points E_jerk is taken on
    (:data:`~htd_refine.optim.energy.JERK_POINT_SETS`).

    ``cam_weight > 0`` adds per-frame camera corrections (joint camera refinement of a camera
    recovered from roots): x grows by 3 columns ``ε_t`` (m, in camera t's frame), the camera
    becomes ``t_w2c + ε_t`` (camera-space points ``R_t P + t_t + ε_t``) and the energy gains
    ``cam_weight / T · Σ_t ‖ε_t‖²``. ε enters no world term, so the frame-to-frame shake that the
    camera-space cues hold but the camera lacks goes into ε (which costs ``cam_weight``) instead of
    the world motion (which costs E_jerk); x_init's ε columns are the prior's centre (zeros).
    """

    body: object
    D: int
    betas: Optional[torch.Tensor]
    x_init: torch.Tensor
    R_w2c: torch.Tensor
    t_w2c: torch.Tensor
    K: torch.Tensor
    fps: float
    cues: CueTensors
    weights: EnergyWeights
    jerk: str = "all"
    #: streaming: the first ``fixed_frames`` frames are constants (zero step); ``x_start``: where
    #: the iterations start (warm start; None = ``x_init``, which the prior term keeps anchoring)
    fixed_frames: int = 0
    x_start: Optional[torch.Tensor] = None
    #: weight of the camera-correction prior; 0 = no camera columns (see the class docstring)
    cam_weight: float = 0.0
    #: its weight on ε's depth component (camera z); None = ``cam_weight``
    cam_weight_depth: Optional[float] = None

    @property
    def T(self) -> int:
        return self.x_init.shape[0]

    @property
    def n_body(self) -> int:
        return self.D + 6

    def split(self, x: torch.Tensor) -> dict:
        D = self.D
        return {"body_pose": x[:, :D], "global_orient": x[:, D:D + 3], "transl": x[:, D + 3:D + 6]}

    def camera_correction(self, x: torch.Tensor) -> Optional[torch.Tensor]:
        """ε (T,3) of x (m, camera frame), or None without camera columns."""
        return x[:, self.n_body:self.n_body + 3] if self.cam_weight > 0 else None

    def t_eff(self, x: torch.Tensor) -> torch.Tensor:
        """The camera translation the camera-space terms see at x (``t_w2c + ε``)."""
        eps = self.camera_correction(x)
        return self.t_w2c if eps is None else self.t_w2c + eps

    def energy(self, x: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """The true energy (through the body), (total, terms)."""
        from .energy import jerk_points

        p = self.split(x)
        o = self.body(p["global_orient"], p["body_pose"], p["transl"], self.betas)
        total, terms = total_energy(o.coco17, p, self.split(self.x_init), self.R_w2c, self.t_eff(x), self.K, self.fps,
                                    self.cues, self.weights, jerk_world=jerk_points(o, self.jerk))
        eps = self.camera_correction(x)
        if eps is not None:
            terms["cam"] = (eps * eps).sum() / self.T
            total = total + ((self.cam_weights() * eps * eps).sum() / self.T)
        return total, terms

    def cam_weights(self) -> torch.Tensor:
        """Prior weights (3,) of ε's x, y, z (camera frame)."""
        wz = self.cam_weight if self.cam_weight_depth is None else self.cam_weight_depth
        return self.x_init.new_tensor([self.cam_weight, self.cam_weight, wz])

    def system(self, x: torch.Tensor, jacobian: str = "auto", matrix_dtype=None):
        """(E, g, Hb) of :func:`gn_system`; every problem :func:`lm_solve` takes has this and ``energy``."""
        return gn_system(self, x, jacobian=jacobian, matrix_dtype=matrix_dtype)

    def jerk_index(self, J: int) -> torch.Tensor:
        coco, joints, feet = list(range(17)), list(range(17, 17 + J)), list(range(17 + J, 21 + J))
        idx = {"all": joints + feet, "all+coco17": joints + feet + coco, "coco17": coco}[self.jerk]
        return torch.tensor(idx, device=self.x_init.device)


# ---------------------------------------------------------------------------------------
# Gauss–Newton system
# ---------------------------------------------------------------------------------------
def _stencil(M: torch.Tensor, adj: torch.Tensor, u0: int, a, w: torch.Tensor, res: torch.Tensor) -> torch.Tensor:
    """Accumulate one finite-difference term into the per-row weights M (F,4,R) and adjoints adj (F,R).

    Residual k (local index, frames u0+k .. u0+k+L−1 of the chunk) is ``res_k = Σ_m a_m Y_{u0+k+m} − ŷ``
    (res (U,R), given), weight w (U,R) or (U,1). Returns Σ w res².
    """
    U, L = res.shape[0], len(a)
    wr = w * res
    for m1 in range(L):
        adj[u0 + m1:u0 + m1 + U] += a[m1] * wr
        for m2 in range(m1, L):
            M[u0 + m1:u0 + m1 + U, m2 - m1] += (a[m1] * a[m2]) * w
    return (wr * res).sum()


def zeros_buffer(owner, name: str, shape, dtype, device) -> torch.Tensor:
    """A zeroed tensor kept on ``owner`` between iterations: refilling mapped memory is much
    cheaper than faulting in a fresh 100 MB–1 GB allocation every iteration."""
    buf = owner.__dict__.get(name)
    if buf is None or tuple(buf.shape) != tuple(shape) or buf.dtype != dtype or buf.device != torch.device(device):
        buf = torch.zeros(shape, dtype=dtype, device=device)
        owner.__dict__[name] = buf
    else:
        buf.zero_()
    return buf


def _band_products(Hb: torch.Tensor, s: int, B: torch.Tensor, M: torch.Tensor, offsets: int) -> None:
    """Hb[s+i, d] += B_iᵀ diag(M[i,d]) B_{i+d} for the chunk's frames i (B (F,R,n), M (F,4,R))."""
    F = B.shape[0]
    for d in range(offsets):
        if F - d <= 0:
            break
        Bw = B[:F - d] * M[:F - d, d, :, None]
        Hb[s:s + F - d, d] += Bw.transpose(1, 2) @ B[d:]


def gn_system(prob: Problem, x: torch.Tensor, chunk: int = CHUNK_FRAMES, jacobian: str = "auto",
              matrix_dtype: Optional[torch.dtype] = None):
    """(E, g, Hb) at x: energy from the residuals (equals :meth:`Problem.energy`), g = JᵀWr (T,n)
    (half the gradient), Hb (T,4,n,n) with ``Hb[t,d] = H_{t,t+d}`` (zero past the end).

    E and g are computed in x's dtype; the matrix products (most of the cost) in
    ``matrix_dtype`` (default: x's).
    """
    mdt = matrix_dtype or x.dtype
    T, n = x.shape
    D, w, c = prob.D, prob.weights, prob.cues
    dev, dt = x.device, x.dtype
    K = prob.K.expand(T, 3, 3) if prob.K.dim() == 2 else prob.K
    g = x.new_zeros(T, n)
    Hb = zeros_buffer(prob, "_Hb", (T, 4, n, n), mdt, x.device)
    E = x.new_zeros(())
    use_v = c.vel is not None and bool(w.vel)
    use_a = c.acc is not None and bool(w.acc)
    use_k = c.kp2d is not None and bool(w.kp2d)
    use_j = bool(w.jerk)
    for s in range(0, T, chunk):
        e = min(T, s + chunk)
        f = min(T, e + 3)  # residuals starting in [s, e) reach up to frame e+2
        F = f - s
        nb = prob.n_body
        P, A = point_jacobians(prob.body, x[s:f, :nb], D, prob.betas, jacobian)
        if n > nb:  # camera columns: no world point depends on them
            A = torch.cat((A, A.new_zeros(*A.shape[:-1], n - nb)), -1)
        J = P.shape[1] - 21
        # -- camera-space terms on COCO-17 ---------------------------------------------
        if use_v or use_a or use_k:
            R, tt = prob.R_w2c[s:f], prob.t_eff(x)[s:f]
            Xc = torch.einsum("tij,tnj->tni", R, P[:, :17]) + tt[:, None]
            C = torch.einsum("tij,tnjk->tnik", R, A[:, :17])  # (F,17,3,n)
            if n > nb:  # ∂(R P + t + ε)/∂ε = I
                C[..., nb:nb + 3] = torch.eye(3, dtype=dt, device=dev)
        if use_v or use_a:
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
                    E = E + _stencil(M, adj, 0, (-fps, fps), wt, res)
            if use_a:  # residual u = 1..T−2 on frames (u−1, u, u+1); starts s..min(e, T−2)−1
                u_hi = min(e, T - 2)
                if u_hi > s:
                    f2 = prob.fps ** 2
                    U = u_hi - s
                    res = (Y[2:U + 2] - 2 * Y[1:U + 1] + Y[:U]) * f2 - c.acc[s + 1:u_hi + 1].reshape(-1, 51)
                    cw = None if c.acc_conf is None else c.acc_conf[s + 1:u_hi + 1].repeat_interleave(3, -1)
                    wt = (w.acc / (T - 2)) * (torch.ones_like(res) if cw is None else cw)
                    E = E + _stencil(M, adj, 0, (f2, -2 * f2, f2), wt, res)
            Cf = C.reshape(F, 51, n)
            _band_products(Hb, s, Cf.to(mdt), M.to(mdt), 3)
            g[s:f] += (Cf.transpose(1, 2) @ adj[..., None])[..., 0]
        if use_k:  # per frame, frames s..e−1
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
            g[s:e] += (Pi.transpose(1, 2) @ (wt * r2)[..., None])[..., 0]
            Pm = Pi.to(mdt)
            Hb[s:e, 0] += (Pm * wt[..., None].to(mdt)).transpose(1, 2) @ Pm
        if use_j and T > 3:  # residual u = 0..T−4 on frames u..u+3 (world points)
            idx = prob.jerk_index(J)
            B = A[:, idx].reshape(F, -1, n)
            Yj = P[:, idx].reshape(F, -1)
            u_hi = min(e, T - 3)
            if u_hi > s:
                U = u_hi - s
                res = Yj[3:U + 3] - 3 * Yj[2:U + 2] + 3 * Yj[1:U + 1] - Yj[:U]
                M = x.new_zeros(F, 4, 1)
                adj = x.new_zeros(F, Yj.shape[1])
                wt = x.new_full((U, 1), w.jerk / (T - 3))
                E = E + _stencil(M, adj, 0, (-1.0, 3.0, -3.0, 1.0), wt, res)
                Bm, Mm = B.to(mdt), M.to(mdt)
                for d in range(4):
                    if F - d > 0:
                        Hb[s:s + F - d, d] += Mm[:F - d, d, 0, None, None] * (Bm[:F - d].transpose(1, 2) @ Bm[d:])
                g[s:f] += (B.transpose(1, 2) @ adj[..., None])[..., 0]
    nb = prob.n_body
    if w.reg:
        wr = w.reg / T
        dx = x[:, :nb] - prob.x_init[:, :nb]
        E = E + wr * (dx * dx).sum()
        g[:, :nb] += wr * dx
        Hb[:, 0, :nb, :nb] += wr * torch.eye(nb, dtype=mdt, device=dev)
    if n > nb:  # camera-correction prior (ε's centre is zero)
        wc = prob.cam_weights().to(dt) / T
        eps = x[:, nb:]
        E = E + (wc * eps * eps).sum()
        g[:, nb:] += wc * eps
        Hb[:, 0, nb:, nb:] += torch.diag(wc).to(mdt)
    return E, g, Hb


# ---------------------------------------------------------------------------------------
# Linear solvers for (H + μI) δ = −g
# ---------------------------------------------------------------------------------------
class BandedFactor:
    """LAPACK banded Cholesky of ``H + μI`` (upper storage, kd = 4n − 1), CPU, float64, via SciPy."""

    def __init__(self, Hb: torch.Tensor):
        T, _, n, _ = Hb.shape
        self.T, self.n, self.N, self.kd = T, n, T * n, 4 * n - 1
        H = Hb.detach().cpu().numpy()
        # Column b of block column c holds, from the top of the band down, H_{c−3,c}, H_{c−2,c},
        # H_{c−1,c} and the upper part of H_{c,c}, shifted down by n − 1 − b: with Q_c the 4n×n
        # stack of those blocks, ab[n − 1 − b + k, c·n + b] = Q_c[k, b] (ab[kd + i − j, j] = H[i, j]).
        Q = np.zeros((T, 4 * n, n))
        for d in (1, 2, 3):
            if T - d > 0:
                Q[d:, (3 - d) * n:(4 - d) * n] = H[:T - d, d]
        Q[:, 3 * n:] = np.triu(H[:, 0])
        Z = np.zeros((T, n, 5 * n))
        Qt = Q.transpose(0, 2, 1)  # (T, b, k)
        for b in range(n):
            Z[:, b, n - 1 - b:n - 1 - b + 4 * n] = Qt[:, b]
        self.ab = Z[:, :, :4 * n].reshape(self.N, 4 * n).T.copy()
        self.dtype = Hb.dtype
        self.cb = None

    def factor(self, mu: float) -> None:
        from scipy.linalg import cholesky_banded

        ab = self.ab.copy()
        ab[self.kd] += mu
        self.cb = cholesky_banded(ab, lower=False, overwrite_ab=True, check_finite=False)

    def solve(self, rhs: torch.Tensor) -> torch.Tensor:
        from scipy.linalg import cho_solve_banded

        sol = cho_solve_banded((self.cb, False), rhs.detach().cpu().numpy().reshape(self.N), check_finite=False)
        return torch.as_tensor(sol.reshape(self.T, self.n), dtype=rhs.dtype, device=rhs.device)


class BlockTriFactor:
    """Block-tridiagonal Cholesky of ``H + μI`` over super-blocks of ``group`` ≥ 3 frames, in torch.

    With 3-frame super-blocks (b = 3n) the block half-bandwidth of 3 frames becomes 1 super-block:
    ``S_i`` on the diagonal, ``U_i = H[block i, block i+1]`` above it; ``L_i L_iᵀ = S_i + μI − W_{i−1} W_{i−1}ᵀ``,
    ``W_i = U_iᵀ L_i^{−T}``. Any device; the flops are those of a banded Cholesky.
    """

    def __init__(self, Hb: torch.Tensor, group: int = 3, reuse: Optional["BlockTriFactor"] = None):
        T, _, n, _ = Hb.shape
        self.T, self.n, self.group = T, n, group
        G = -(-T // group)
        self.G, b = G, group * n
        pad = G * group - T
        eye = torch.eye(n, dtype=Hb.dtype, device=Hb.device)
        if pad:  # padding frames: identity blocks, decoupled from the rest
            Hp = Hb.new_zeros(pad, 4, n, n)
            Hp[:, 0] = eye
            Hb = torch.cat((Hb, Hp))
        owner = reuse if reuse is not None else self
        S = zeros_buffer(owner, "_S", (G, b, b), Hb.dtype, Hb.device)
        U = zeros_buffer(owner, "_U", (G, b, b), Hb.dtype, Hb.device)
        self._S, self._U = S, U
        for i in range(group):
            for d in range(4):
                j = i + d
                blk = Hb[i::group, d]  # frame g·group+i with frame g·group+j
                if j < group:
                    S[:, i * n:(i + 1) * n, j * n:(j + 1) * n] = blk
                    if d:
                        S[:, j * n:(j + 1) * n, i * n:(i + 1) * n] = blk.transpose(1, 2)
                else:
                    U[:, i * n:(i + 1) * n, (j - group) * n:(j - group + 1) * n] = blk
        self.S, self.U, self.dtype = S, U, Hb.dtype
        self.eye_b = torch.eye(b, dtype=Hb.dtype, device=Hb.device)

    def factor(self, mu: float) -> None:
        self._factor(mu)

    def _factor(self, mu: float) -> None:
        Ls, Ws = [], []
        W = None
        for i in range(self.G):
            Si = self.S[i] + mu * self.eye_b
            if W is not None:
                Si = Si - W @ W.transpose(0, 1)
            L = torch.linalg.cholesky(Si)
            Ls.append(L)
            if i + 1 < self.G:
                W = torch.linalg.solve_triangular(L, self.U[i], upper=False).transpose(0, 1)
                Ws.append(W)
        self.Ls, self.Ws = Ls, Ws

    def solve(self, rhs: torch.Tensor) -> torch.Tensor:
        return self._solve(rhs)

    def _solve(self, rhs: torch.Tensor) -> torch.Tensor:
        G, n, T = self.G, self.n, self.T
        r = rhs.new_zeros(G * self.group, n)
        r[:T] = rhs
        r = r.reshape(G, -1, 1)
        y = []
        for i in range(G):
            ri = r[i] if i == 0 else r[i] - self.Ws[i - 1] @ y[i - 1]
            y.append(torch.linalg.solve_triangular(self.Ls[i], ri, upper=False))
        xs = [None] * G
        for i in reversed(range(G)):
            yi = y[i] if i == G - 1 else y[i] - self.Ws[i].transpose(0, 1) @ xs[i + 1]
            xs[i] = torch.linalg.solve_triangular(self.Ls[i].transpose(0, 1), yi, upper=True)
        return torch.cat(xs).reshape(-1, n)[:T]


class _one_thread:
    """Run a block with ``threads`` intra-op threads (None: leave torch's setting).

    The solver is thousands of small ops in sequence (225×225 blocks, per-chunk products): with
    more intra-op threads each op synchronises them, which measured 10× slower on the shared
    2-core machine (300 frames: 1.2 s with 1 thread, 12.9 s with 2, load ≈ 2)."""

    def __init__(self, threads: Optional[int] = 1):
        self.threads = threads

    def __enter__(self):
        self.n = torch.get_num_threads()
        if self.threads is not None and self.threads != self.n:
            torch.set_num_threads(self.threads)

    def __exit__(self, *exc):
        if self.threads is not None and self.threads != self.n:
            torch.set_num_threads(self.n)


def make_factor(Hb: torch.Tensor, method: str = "blocktri", reuse=None):
    """The factorisation object for Hb; ``reuse``: a previous one whose buffers may be recycled."""
    if method == "banded":
        return BandedFactor(Hb)
    if method == "blocktri":
        return BlockTriFactor(Hb, reuse=reuse if isinstance(reuse, BlockTriFactor) else None)
    raise ValueError(f"linear solver must be banded or blocktri, got {method!r}")


def solve_damped(Hb: torch.Tensor, mu: float, rhs: torch.Tensor, method: str = "blocktri") -> torch.Tensor:
    """Solve ``(H + μI) δ = rhs`` for the block-banded H of :func:`gn_system`."""
    f = make_factor(Hb, method)
    f.factor(mu)
    return f.solve(rhs)


# ---------------------------------------------------------------------------------------
# Progress and the LM loop
# ---------------------------------------------------------------------------------------
def lm_solve(prob: Problem, settings: LMSettings = LMSettings(), progress: bool = False,
             on_accept: Optional[Callable[[torch.Tensor], None]] = None) -> tuple[torch.Tensor, dict]:
    """See :func:`_lm_solve`; runs with ``settings.threads`` intra-op threads."""
    with _one_thread(settings.threads):
        return _lm_solve(prob, settings, progress, on_accept)


def _lm_solve(prob: Problem, settings: LMSettings, progress: bool,
              on_accept: Optional[Callable[[torch.Tensor], None]]) -> tuple[torch.Tensor, dict]:
    """Minimise ``prob.energy`` from ``prob.x_init``; returns (x (T,n), info).

    Each *full* iteration builds the Gauss–Newton system at x, factors ``H + μI`` and takes
    the damped step (refactoring with a larger μ after a rejected step). It is followed by up
    to ``chord_steps`` *chord* steps, which reuse that factorisation with the exact gradient at
    the new x (one forward + backward of the body, no new Jacobian or factorisation); a chord
    step is kept only if the true energy goes down. Stops when the predicted decrease of the
    next step, or the decrease of an accepted step, is below ``ftol·E`` (relative), when
    ``‖∂E/∂x‖∞ < gtol``, or after ``max_iters`` full iterations.

    info: ``history`` (one dict per accepted step: energy after it, ‖∂E/∂x‖∞ before it, μ,
    ``kind`` full|chord, rejected trial steps, seconds), ``iters`` (accepted steps),
    ``full_iters`` (factorisations' iterations), ``stop`` ("ftol", "gtol", "max_iters",
    "no_decrease"), ``energy_initial`` / ``energy_final``. ``on_accept(x)`` is called with
    every accepted state.
    """
    x = (prob.x_init if prob.x_start is None else prob.x_start).clone()
    E = float(prob.energy(x)[0])
    E0 = E
    hist: list[dict] = []
    stop = "max_iters"
    mu, nu = None, 2.0
    bar = Progress(progress, settings.max_iters, f"refine (lm) {prob.T} frames")
    t0 = time.perf_counter()
    full = 0
    fac = None

    def accept(x_new, E_new, gmax, kind, rejects, t_it):
        rec = {"energy": E_new, "grad_max": gmax, "mu": mu, "kind": kind, "rejected": rejects,
               "seconds": time.perf_counter() - t_it}
        hist.append(rec)
        bar.update(len(hist), {"E": E_new, "|g|": gmax, "lambda": mu})
        if on_accept is not None:
            on_accept(x_new)

    def true_grad(x):
        with torch.enable_grad():
            xr = x.detach().clone().requires_grad_(True)
            Et = prob.energy(xr)[0]
            (gr,) = torch.autograd.grad(Et, xr)
        return gr

    while full < settings.max_iters:
        full += 1
        t_it = time.perf_counter()
        _, g, Hb = prob.system(x, jacobian=settings.jacobian, matrix_dtype=getattr(torch, settings.matrix_dtype))
        if prob.fixed_frames:  # pinned frames: identity rows, no coupling, zero gradient -> zero step
            g[:prob.fixed_frames] = 0
            Hb[:prob.fixed_frames] = 0
            Hb[:prob.fixed_frames, 0] = torch.eye(Hb.shape[-1], dtype=Hb.dtype, device=Hb.device)
        gmax = 2.0 * float(g.abs().max())  # ∂E/∂x = 2 JᵀWr
        if gmax < settings.gtol:
            stop = "gtol"
            break
        if mu is None:
            mu = settings.mu0 * float(torch.diagonal(Hb[:, 0], dim1=-2, dim2=-1).mean())
        fac = make_factor(Hb, settings.linear_solver, reuse=fac)
        del Hb
        rejects = 0
        while True:
            try:
                fac.factor(mu)
            except (torch.linalg.LinAlgError, np.linalg.LinAlgError):
                fac_ok = False  # not positive definite in this precision: damp more
            else:
                fac_ok = True
            if not fac_ok:
                mu *= nu
                nu *= 2.0
                rejects += 1
                if rejects >= settings.max_rejects:
                    break
                continue
            delta = fac.solve(-g.to(fac.dtype)).to(x.dtype)
            x_new = x + delta
            E_new = float(prob.energy(x_new)[0])
            pred = float(-(g * delta).sum() + mu * (delta * delta).sum())
            rho = (E - E_new) / pred if pred > 0 else -1.0
            if math.isfinite(E_new) and E_new < E and rho > 0:
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            mu *= nu
            nu *= 2.0
            rejects += 1
            if rejects >= settings.max_rejects:
                break
        if rejects >= settings.max_rejects:
            stop = "no_decrease"
            break
        rel = (E - E_new) / max(abs(E), 1e-300)
        x, E = x_new, E_new
        accept(x, E, gmax, "full", rejects, t_it)
        if rel < settings.ftol:
            stop = "ftol"
            break
        # -- chord steps: the same factorisation (and μ), the exact gradient at the new x ----
        done = False
        # Far from the optimum (a large relative decrease) the Jacobian changes too much for
        # the old factorisation to be a good model: go straight to the next full iteration.
        for _ in range(settings.chord_steps if rel < settings.chord_below else 0):
            t_it = time.perf_counter()
            gh = 0.5 * true_grad(x)
            if prob.fixed_frames:
                gh[:prob.fixed_frames] = 0
            gmax = 2.0 * float(gh.abs().max())
            if gmax < settings.gtol:
                stop, done = "gtol", True
                break
            delta = fac.solve(-gh.to(fac.dtype)).to(x.dtype)
            pred = float(-(gh * delta).sum() + mu * (delta * delta).sum())
            if pred < settings.ftol * abs(E):
                stop, done = "ftol", True
                break
            x_new = x + delta
            E_new = float(prob.energy(x_new)[0])
            if not (math.isfinite(E_new) and E_new < E):
                break  # the old model no longer fits: a full iteration
            rel = (E - E_new) / max(abs(E), 1e-300)
            x, E = x_new, E_new
            accept(x, E, gmax, "chord", 0, t_it)
            if rel < settings.ftol:
                stop, done = "ftol", True
                break
        if done:
            break
    bar.close()
    info = {"history": hist, "iters": len(hist), "full_iters": full, "stop": stop, "energy_initial": E0,
            "energy_final": E, "seconds": time.perf_counter() - t0}
    return x, info


def as_float64_body(body):
    """The body itself if already float64, else a float64 copy (the solve needs float64)."""
    if body.dtype == torch.float64:
        return body
    return copy.deepcopy(body).to(dtype=torch.float64)
