"""Block-banded least-squares algebra shared by the LM solver (:mod:`.solver_lm`) and the contact IK (:mod:`.ik_gn`).

Both problems are sums of squared residuals that each touch at most 4 consecutive frames, so their
Gauss–Newton matrix ``H = JᵀWJ`` is block-banded: n×n blocks with a block half-bandwidth of 3, stored as
``Hb (T,4,n,n)`` with ``Hb[t,d] = H_{t,t+d}`` (zero past the end). This module holds what both build and
solve it with:

* the accumulation of finite-difference terms (:func:`stencil`) and of the band products
  ``Bᵢᵀ diag(m) B_{i+d}`` (:func:`band_products`, :func:`scalar_band_products`, :func:`diag_products`);
* pinned frames (:func:`pin_frames`: identity rows, zero gradient, so a zero step);
* the factorisations of ``H + μI`` (:class:`BandedFactor`: LAPACK ``pbtrf`` through SciPy;
  :class:`BlockTriFactor`: a block-tridiagonal Cholesky in torch over 3-frame super-blocks);
* the damping (:class:`Damping`, Nielsen's rule) and the damped step (:func:`damped_step`).

Every function keeps the floating-point operations, and their order, of the code it came from
(issue 23: outputs bit-identical before and after the move).
"""
from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np
import torch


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


# ---------------------------------------------------------------------------------------
# Assembly
# ---------------------------------------------------------------------------------------
def stencil(M: torch.Tensor, adj: torch.Tensor, u0: int, a, w: torch.Tensor, res: torch.Tensor) -> torch.Tensor:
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


def band_products(Hb: torch.Tensor, s: int, B: torch.Tensor, M: torch.Tensor, offsets: int, groups=None) -> None:
    """Hb[s+i, d] += B_iᵀ diag(M[i,d]) B_{i+d} for the chunk's frames i (B (F,R,n), M (F,4,R)), in Hb's dtype.

    ``groups`` (:class:`.band_sparse.RowGroups` of B's zero structure): the same products by groups of rows."""
    if groups is not None:
        from .band_sparse import band_products as by_groups

        return by_groups(Hb, s, B, M, offsets, groups)
    B, M = B.to(Hb.dtype), M.to(Hb.dtype)
    F = B.shape[0]
    for d in range(offsets):
        if F - d <= 0:
            break
        Bw = B[:F - d] * M[:F - d, d, :, None]
        Hb[s:s + F - d, d] += Bw.transpose(1, 2) @ B[d:]


def scalar_band_products(Hb: torch.Tensor, s: int, B: torch.Tensor, M: torch.Tensor, groups=None) -> None:
    """Hb[s+i, d] += M[i,d] · B_iᵀ B_{i+d}, d = 0..3, for one weight per row pair (M (F,4,1)), in Hb's dtype.

    The weight multiplies the product (not B first, as in :func:`band_products`): another rounding.
    ``groups``: by groups of rows (:mod:`.band_sparse`)."""
    if groups is not None:
        from .band_sparse import scalar_band_products as by_groups

        return by_groups(Hb, s, B, M, groups)
    Bm, Mm = B.to(Hb.dtype), M.to(Hb.dtype)
    F = B.shape[0]
    for d in range(4):
        if F - d > 0:
            Hb[s:s + F - d, d] += Mm[:F - d, d, 0, None, None] * (Bm[:F - d].transpose(1, 2) @ Bm[d:])


def diag_products(Hb: torch.Tensor, s: int, B: torch.Tensor, w: torch.Tensor, groups=None) -> None:
    """Hb[s+i, 0] += B_iᵀ diag(w_i) B_i for per-frame residuals (B (F,R,n), w (F,R)), in Hb's dtype.

    ``groups``: by groups of rows (:mod:`.band_sparse`)."""
    if groups is not None:
        from .band_sparse import diag_products as by_groups

        return by_groups(Hb, s, B, w, groups)
    Bm = B.to(Hb.dtype)
    Hb[s:s + B.shape[0], 0] += (Bm * w[..., None].to(Hb.dtype)).transpose(1, 2) @ Bm


def add_jt(g: torch.Tensor, s: int, B: torch.Tensor, r: torch.Tensor) -> None:
    """g[s+i] += B_iᵀ r_i (B (F,R,n), r (F,R)): a term's share of JᵀWr.

    As row vectors ``r_iᵀ B_i``: the same sums, 2.7x faster than ``B_iᵀ r_i`` as a batched matrix-vector
    product here (float64 rounding of another order, ~1e-16 relative)."""
    g[s:s + B.shape[0]] += (r[:, None, :].to(B.dtype) @ B)[:, 0]


def pin_frames(g: torch.Tensor, Hb: torch.Tensor, k: int) -> None:
    """The first k frames become constants: identity rows, no coupling, zero gradient, so a zero step."""
    g[:k] = 0
    Hb[:k] = 0
    Hb[:k, 0] = torch.eye(Hb.shape[-1], dtype=Hb.dtype, device=Hb.device)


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

    @property
    def recyclable(self) -> bool:
        """Whether :func:`make_factor` reuses this factor's buffers for the next system (``reuse``): the torch one's
        (``zeros_buffer``), not the CPU one's, whose blocks are new per factorisation. The LM keeps a factor that is
        not recyclable no longer than its system: its ≈ 135 MB of blocks at 1,000 frames otherwise held the heap
        open while the next system faulted in fresh pages (issue 22: 20–30k faults, ≈ 80 MB of peak fewer)."""
        return self._cpu is None

    def __init__(self, Hb: torch.Tensor, group: int = 3, reuse: Optional["BlockTriFactor"] = None,
                 backend: str = "auto"):
        T, _, n, _ = Hb.shape
        self.T, self.n, self.group = T, n, group
        G = -(-T // group)
        self.G, b = G, group * n
        self.dtype = Hb.dtype
        self._cpu = None
        if backend == "auto":
            backend = "cpu" if Hb.device.type == "cpu" and Hb.dtype in (torch.float32, torch.float64) else "torch"
        if backend == "cpu":
            # SciPy's BLAS/LAPACK on the zero structure of U, reading Hb in place: the same factor up to
            # rounding, about 2x faster here and without the (G,b,b) copies (optim/blocktri_cpu.py)
            from .blocktri_cpu import CPUBlockTri

            self._cpu = CPUBlockTri(Hb.detach().numpy(), group, threads=torch.get_num_threads())
            return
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
        self.S, self.U = S, U
        self.eye_b = torch.eye(b, dtype=Hb.dtype, device=Hb.device)

    def factor(self, mu: float) -> None:
        if self._cpu is not None:
            self._cpu.factor(mu)
        else:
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
        if self._cpu is None:
            return self._solve(rhs)
        return torch.from_numpy(self._cpu.solve(rhs.detach().numpy())).to(rhs.dtype)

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
# Damping
# ---------------------------------------------------------------------------------------
class Damping:
    """Levenberg–Marquardt damping μ by Nielsen's rule.

    μ starts at ``mu0 · mean(diag H)`` (:meth:`start`, once); after an accepted step with gain ratio ρ
    (actual / predicted decrease) ``μ ← μ·max(1/3, 1 − (2ρ − 1)³), ν ← 2``; after a rejected one
    ``μ ← μ·ν, ν ← 2ν``."""

    def __init__(self, mu0: float):
        self.mu0 = mu0
        self.mu: Optional[float] = None
        self.nu = 2.0

    def start(self, Hb: torch.Tensor) -> None:
        if self.mu is None:
            self.mu = self.mu0 * float(torch.diagonal(Hb[:, 0], dim1=-2, dim2=-1).mean())

    def accept(self, rho: float) -> None:
        self.mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        self.nu = 2.0

    def reject(self) -> None:
        self.mu *= self.nu
        self.nu *= 2.0

    def predicted(self, g: torch.Tensor, delta: torch.Tensor) -> float:
        """The model's decrease ``−gᵀδ + μ‖δ‖²`` of step δ (g half the gradient), as the energy counts it."""
        return float(-(g * delta).sum() + self.mu * (delta * delta).sum())


def damped_step(fac, g: torch.Tensor, x: torch.Tensor, E: float, energy: Callable[[torch.Tensor], torch.Tensor],
                damping: Damping, max_rejects: int):
    """The damped Gauss–Newton step from x: factor ``H + μI`` (``fac``), solve ``δ = −(H + μI)⁻¹ g``, keep
    ``x + δ`` if the true ``energy`` goes down with ρ > 0, else damp more and retry (a failed factorisation,
    not positive definite in the matrix precision, also damps more).

    Returns ``(x_new, E_new, rejects)``; ``x_new`` is None once ``max_rejects`` trials were rejected."""
    rejects = 0
    while True:
        try:
            fac.factor(damping.mu)
        except (torch.linalg.LinAlgError, np.linalg.LinAlgError):
            pass  # not positive definite in this precision: damp more
        else:
            delta = fac.solve(-g.to(fac.dtype)).to(x.dtype)
            x_new = x + delta
            E_new = float(energy(x_new))
            pred = damping.predicted(g, delta)
            rho = (E - E_new) / pred if pred > 0 else -1.0
            if math.isfinite(E_new) and E_new < E and rho > 0:
                damping.accept(rho)
                return x_new, E_new, rejects
        damping.reject()
        rejects += 1
        if rejects >= max_rejects:
            return None, None, rejects
