"""The block-tridiagonal Cholesky of :class:`~.banded.BlockTriFactor` on the CPU, through SciPy's BLAS/LAPACK.

Same algorithm as the torch loop (super-blocks of 3 frames: ``L_i L_iᵀ = S_i + μI − X_{i−1}ᵀ X_{i−1}``,
``X_i = L_i⁻¹ U_i``), two differences, both for speed (issue 22: 1,000 frames end to end in ≤ 3 s):

* **Structure.** ``U_i = H[block i, block i+1]`` couples frame ``3i + p`` with frame ``3i + 3 + q`` only when
  ``q ≤ p`` (at most 3 frames apart), so U is block lower-triangular in n×n frame blocks and so is
  ``X = L⁻¹ U`` (L is lower-triangular). Column block q of X is a solve with the trailing
  ``(3 − q)n`` rows of L only, and ``XᵀX`` is the sum over X's row blocks p of a symmetric rank update
  of its first ``p + 1`` column blocks. About 18 n³ multiply-adds per super-block instead of 45
  (a dense triangular solve and a dense product ``W Wᵀ``).
* **Calls.** SciPy's ``?potrf``/``?trsm``/``?syrk``/``?trsv`` take 0.4–0.6× the time of torch's
  ``cholesky``/``solve_triangular``/``matmul`` on these 225×225 float32 blocks on this machine (one thread;
  ``python benchmarks/refine_speed.py --factor``). The factorisation calls them in place on sub-matrices
  through ctypes (:mod:`htd_refine.core.openblas`, ``blocktri_split.SplitBlockTri.eliminate``): the same L and X
  bit for bit as the f2py wrappers, which copy every sub-matrix in and out, with 10–25 % less CPU (issue 22,
  round 9); the f2py path stays where the library cannot be reached that way.

The zero blocks are never added, so the factor equals the dense one up to the rounding of a different
summation order (float noise; tests/optim/test_banded.py checks it against a dense solve).
"""
from __future__ import annotations

import numpy as np

from ..core.lapack import blas_threads


def _funcs(dtype: np.dtype):
    from ..core.lapack import routines

    blas, lapack = routines()
    p = {np.dtype(np.float32): "s", np.dtype(np.float64): "d"}[np.dtype(dtype)]
    return (getattr(lapack, p + "potrf"), getattr(blas, p + "trsm"), getattr(blas, p + "syrk"),
            getattr(blas, p + "trsv"))


class CPUBlockTri:
    """Factor and solve for a block band ``Hb (T,4,n,n)`` (NumPy, ``Hb[t,d] = H_{t,t+d}``, zero past the end).

    The super-blocks are read from Hb one at a time as the factorisation reaches them (no (T/3, 3n, 3n)
    copies of the whole band), so Hb must not change while this object is used; the frames that pad the
    last super-block are identity rows."""

    def __init__(self, Hb: np.ndarray, group: int = 3, threads: int = 1):
        self.H, self.group, self.threads = Hb, group, threads
        self.T, self.n = Hb.shape[0], Hb.shape[2]
        self.G, self.b = -(-self.T // group), group * self.n
        self.dtype = Hb.dtype
        self.potrf, self.trsm, self.syrk, self.trsv = _funcs(Hb.dtype)
        self.Ls: list = []
        self.Xs: list = []
        from .blocktri_split import split_factor

        # from both ends from blocktri_split.MIN_FRAMES frames on (in two threads where set_halves allows); else None
        self.split = split_factor(Hb, group)

    def _diag_block(self, i: int, mu: float) -> np.ndarray:
        """S_i + μI, its lower triangle (what potrf reads), Fortran order."""
        n, g, H = self.n, self.group, self.H
        S = np.zeros((self.b, self.b), self.dtype, order="F")
        for q in range(g):
            t = i * g + q
            if t >= self.T:
                S[q * n:(q + 1) * n, q * n:(q + 1) * n] = np.eye(n, dtype=self.dtype)
                continue
            for p in range(q, min(g, q + 4)):  # frame block p ≥ q: H_{t+p−q, t} = H_{t, t+p−q}ᵀ
                S[p * n:(p + 1) * n, q * n:(q + 1) * n] = H[t, p - q].T
        S.flat[::self.b + 1] += self.dtype.type(mu)  # the diagonal (every (b+1)-th element in either order)
        return S

    def _coupling(self, i: int) -> np.ndarray:
        """U_i = H[block i, block i+1], Fortran order: frame 3i+p with frame 3i+3+q, nonzero for q ≤ p."""
        n, g, H = self.n, self.group, self.H
        U = np.zeros((self.b, self.b), self.dtype, order="F")
        for p in range(g):
            t = i * g + p
            if t >= self.T:
                break
            for q in range(g):
                d = g + q - p
                if d <= 3:
                    U[p * n:(p + 1) * n, q * n:(q + 1) * n] = H[t, d]
        return U

    def factor(self, mu: float) -> None:
        """Raises ``np.linalg.LinAlgError`` when a pivot block is not positive definite (in Hb's precision)."""
        with blas_threads(self.threads):  # OpenBLAS's default, one thread per core, costs 10x here
            if self.split is not None:
                self.split.factor(mu)
            else:
                self._factor(mu)

    def _factor(self, mu: float) -> None:
        from ..core.openblas import routines

        R = routines(self.dtype)
        if R is not None:  # the same routines in place through ctypes: the same L and X bit for bit, less CPU
            from .blocktri_split import SplitBlockTri

            self.Ls, self.Xs = SplitBlockTri(self.H, R, self.group).eliminate(self.G, False, mu, couple_last=False)
            return
        self._factor_f2py(mu)

    def _factor_f2py(self, mu: float) -> None:
        """SciPy's f2py wrappers (where its OpenBLAS cannot be reached through ctypes)."""
        n, g, b = self.n, self.group, self.b
        Ls, Xs = [], []
        X = None
        for i in range(self.G):
            Si = self._diag_block(i, mu)
            if X is not None:  # Si −= XᵀX, lower triangle only (potrf reads no other)
                Si = self.syrk(-1.0, X[(g - 1) * n:], beta=1.0, c=Si, trans=1, lower=1, overwrite_c=1)
                for p in range(g - 1):
                    w = (p + 1) * n
                    Si[:w, :w] -= self.syrk(1.0, X[p * n:w, :w], trans=1, lower=1)
            L, info = self.potrf(Si, lower=1, clean=1, overwrite_a=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"block {i}: not positive definite (info {info})")
            Ls.append(L)
            if i + 1 < self.G:
                Uf = self._coupling(i)
                X = np.zeros((b, b), self.dtype, order="F")
                for q in range(g):  # column block q of U has its rows from block q down
                    r = q * n
                    X[r:, r:r + n] = self.trsm(1.0, L[r:, r:], Uf[r:, r:r + n], lower=1)
                Xs.append(X)
        self.Ls, self.Xs = Ls, Xs

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x (T, n) of ``(H + μI) x = rhs`` for rhs (T, n) in Hb's dtype, after :meth:`factor`."""
        with blas_threads(self.threads):
            return self.split.solve(rhs) if self.split is not None else self._solve(rhs)

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        G, b = self.G, self.b
        r = np.zeros((G * self.group, self.n), self.dtype)
        r[:self.T] = rhs
        r = r.reshape(G, b)
        y = []
        for i in range(G):
            ri = r[i] if i == 0 else r[i] - self.Xs[i - 1].T @ y[i - 1]
            y.append(self.trsv(self.Ls[i], ri, lower=1))
        xs = [None] * G
        for i in reversed(range(G)):
            yi = y[i] if i == G - 1 else y[i] - self.Xs[i] @ xs[i + 1]
            xs[i] = self.trsv(self.Ls[i], yi, lower=1, trans=1)
        return np.concatenate(xs).reshape(-1, self.n)[:self.T]
