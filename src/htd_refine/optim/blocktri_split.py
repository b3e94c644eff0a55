"""The block-tridiagonal Cholesky of :class:`~.blocktri_cpu.CPUBlockTri` from both ends at once, in two threads.

Why (issue 22: 1,000 frames end to end in ≤ 3 s, "say how many threads"): the factorisation and its triangular
solves are a chain of small BLAS calls, which two BLAS threads only slow down (each 225×225 call synchronises
them). Split the chain instead: the super-blocks ``0 … m−1`` are eliminated top-down (as the serial factor
does) while ``G−1 … m+1`` are eliminated bottom-up in a second Python thread, and the two meet at the
separator block ``m``:

* top: ``L_i L_iᵀ = S_i + μI − X_{i−1}ᵀ X_{i−1}``, ``X_i = L_i⁻¹ U_i`` for ``i < m``;
* bottom, in reversed frame order (frame ``t`` becomes ``3G−1−t``, so super-block ``k`` is block ``G−1−k`` with
  its frames reversed and the coupling keeps its block lower-triangular zero structure): the same recursion for
  ``k < G−1−m``;
* separator: ``L_m L_mᵀ = S_m + μI − X_{m−1}ᵀX_{m−1} − P X'ᵀX' P`` (P reverses a super-block's frames);
* solve: forward substitution down the top and up the bottom at once, the separator, then back substitution
  out of it both ways at once.

The routines are SciPy's OpenBLAS through ctypes (:mod:`htd_refine.core.openblas`), which releases the GIL
(SciPy's f2py wrappers hold it), the matrix-vector products included (NumPy's would start its own BLAS
threads). It solves the same matrix as the serial factor, rounded in another order: float noise
(``tests/optim/test_blocktri_split.py`` compares it with the serial solve and a float64 dense solve).

The split is chosen by the band's length only (:data:`MIN_FRAMES`), not by the thread count: with one thread
(:func:`set_halves`, set by the pipeline from ``--threads``) the two halves run one after the other in the
caller's thread, the same operations on the same arrays in the same order, so the factor and every solve are
equal bit for bit whatever the thread count (issue 22, round 10: two threads without changing the answer).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

# the halves' switch and runner live in core (PVA-Net's windows use them too); the solver's modules and the tests
# import them from here
from ..core.halves import halves, in_two, set_halves

#: below this many frames the one-ended factor, as the assembly (``gn_halves.MIN_FRAMES``) and the body's pass
#: (``body_halves.MIN_FRAMES``): a second thread would cost more than it saves (a 39-frame stream window's factor
#: and solve: 7.6 ms of CPU in two threads against 6.0 in one, 99 frames 20.2 against 18.5;
#: ``python benchmarks/halves_cost.py --frames 39 --skip-assembly``), and the stream's windows and short clips
#: keep the one-ended factor's bits
MIN_FRAMES = 200

class SplitBlockTri:
    """Factor and solve ``(H + μI) x = rhs`` for a block band ``Hb (T,4,n,n)`` (see the module docstring).

    ``R``: the :class:`~htd_refine.core.openblas.Routines` of Hb's dtype. Hb is read in place, so it must not
    change while this object is used."""

    def __init__(self, Hb: np.ndarray, R, group: int = 3):
        self.H, self.R, self.g = Hb, R, group
        self.T, self.n = Hb.shape[0], Hb.shape[2]
        self.G, self.b = -(-self.T // group), group * self.n
        self.dtype = Hb.dtype
        self.m = self.G // 2  # the separator block
        self.perm = np.concatenate([np.arange(q * self.n, (q + 1) * self.n) for q in reversed(range(group))])

    # ---- blocks of the matrix, in either frame order -------------------------------------------------
    def _frames(self, k: int, reverse: bool) -> list:
        j = self.G - 1 - k if reverse else k
        fr = [j * self.g + q for q in range(self.g)]
        return fr[::-1] if reverse else fr

    def _fill(self, out: np.ndarray, rows: list, cols: list, lower: bool) -> None:
        """out[a, b] (n×n frame blocks) = A_{rows[a], cols[b]}; with ``lower`` only a ≥ b (what potrf reads).

        ``A_{r,c} = H[c, r−c]ᵀ`` for r ≥ c and ``H[r, c−r]`` for r < c, zero beyond 3 frames, so the diagonal
        frame blocks read the same triangle of ``H[t, 0]`` as the serial factor; padding frames are
        identity rows."""
        n, H, T = self.n, self.H, self.T
        for a, r in enumerate(rows):
            for b_, c in enumerate(cols):
                if lower and b_ > a:
                    continue
                blk = out[a * n:(a + 1) * n, b_ * n:(b_ + 1) * n]
                if r >= T or c >= T:
                    if r == c:
                        blk[...] = np.eye(n, dtype=self.dtype)
                    continue
                d = c - r
                if 0 <= d <= 3:
                    blk[...] = H[r, d] if d else H[r, 0].T
                elif -3 <= d < 0:
                    blk[...] = H[c, -d].T

    def _diag(self, k: int, reverse: bool, mu: float) -> np.ndarray:
        S = np.zeros((self.b, self.b), self.dtype, order="F")
        fr = self._frames(k, reverse)
        self._fill(S, fr, fr, lower=True)
        S.flat[::self.b + 1] += self.dtype.type(mu)
        return S

    def _coupling(self, k: int, reverse: bool) -> np.ndarray:
        U = np.zeros((self.b, self.b), self.dtype, order="F")
        self._fill(U, self._frames(k, reverse), self._frames(k + 1, reverse), lower=False)
        return U

    # ---- factorisation -------------------------------------------------------------------------------
    def _minus_xtx(self, sa: int, xa: int) -> None:
        """S −= XᵀX (lower triangle; S, X b×b at addresses sa, xa) on X's zero structure: row block p of X is
        nonzero in column blocks ≤ p."""
        n, g, b, R = self.n, self.g, self.b, self.R
        R.syrk_at(-1.0, b, n, xa + (g - 1) * n * R.itemsize, b, sa, b)
        for p in range(g - 1):
            R.syrk_at(-1.0, (p + 1) * n, n, xa + p * n * R.itemsize, b, sa, b)

    def eliminate(self, count: int, reverse: bool, mu: float, couple_last: bool = True) -> tuple[list, list]:
        """Eliminate ``count`` super-blocks in one frame order: their L blocks (lower triangles; above them
        is not cleared) and couplings X (the last one into the separator; none after the last block without
        ``couple_last``). With ``count = G``, forward and no last coupling, this is the serial factor's
        recursion in the same operations and order: the same L and X bit for bit
        (``CPUBlockTri._factor``)."""
        n, g, b, R = self.n, self.g, self.b, self.R
        Ls, Xs, xa = [], [], None
        for k in range(count):
            S = self._diag(k, reverse, mu)
            sa = R.addr(S)
            if xa is not None:
                self._minus_xtx(sa, xa)
            info = R.potrf_at(b, sa, b)
            if info != 0:
                j = self.G - 1 - k if reverse else k
                raise np.linalg.LinAlgError(f"block {j}: not positive definite (info {info})")
            Ls.append(S)
            if k == count - 1 and not couple_last:
                break
            X = self._coupling(k, reverse)
            xa = R.addr(X)
            for q in range(g):  # column block q of the coupling has its rows from block q down
                r = q * n
                off = (r * b + r) * R.itemsize  # element (r, r) of a b×b Fortran array
                R.trsm_at(b - r, n, sa + off, b, xa + off, b)
            Xs.append(X)
        return Ls, Xs

    def factor(self, mu: float) -> None:
        """Raises ``np.linalg.LinAlgError`` when a pivot block is not positive definite."""
        m, G, R = self.m, self.G, self.R
        if G < 3:
            raise ValueError("the split factorisation needs at least 3 super-blocks")
        (self.Lt, self.Xt), (self.Lb, self.Xb) = in_two(lambda: self.eliminate(m, False, mu),
                                                        lambda: self.eliminate(G - 1 - m, True, mu))
        S = self._diag(m, False, mu)
        self._minus_xtx(R.addr(S), R.addr(self.Xt[-1]))
        # the bottom's Schur update P X'ᵀX' P, back in frame order (columns of X' permuted; OpenBLAS through
        # ctypes, not NumPy's `@`, whose own thread count could change its rounding)
        Xp = np.asfortranarray(self.Xb[-1][:, self.perm])
        R.syrk_at(-1.0, self.b, self.b, R.addr(Xp), self.b, R.addr(S), self.b)
        info = R.potrf_at(self.b, R.addr(S), self.b)
        if info != 0:
            raise np.linalg.LinAlgError(f"block {m}: not positive definite (info {info})")
        self.Lm = S
        # the solves' addresses, once per factorisation (an array's address costs ~5 µs to read)
        self._addr = {key: [R.addr(a) for a in arrs] for key, arrs in
                      (("Lt", self.Lt), ("Xt", self.Xt), ("Lb", self.Lb), ("Xb", self.Xb))}

    # ---- solve ---------------------------------------------------------------------------------------
    def _sweep(self, Y: np.ndarray, L: list, X: list, forward: bool) -> None:
        """In place on the rows of Y (count + 1, b), the last row the separator's (set before ``forward=False``):
        forward ``y_k = L_k⁻¹ (r_k − X_{k−1}ᵀ y_{k−1})``, or back ``x_k = L_k⁻ᵀ (y_k − X_k x_{k+1})``."""
        R, b = self.R, self.b
        ya, step = R.addr(Y), b * R.itemsize
        count = len(L)
        if forward:
            for k in range(count):
                if k:
                    R.gemv_at(b, b, -1.0, X[k - 1], ya + (k - 1) * step, 1.0, ya + k * step, trans=True)
                R.trsv_at(b, L[k], ya + k * step)
        else:
            for k in reversed(range(count)):
                R.gemv_at(b, b, -1.0, X[k], ya + (k + 1) * step, 1.0, ya + k * step)
                R.trsv_at(b, L[k], ya + k * step, trans=True)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x (T, n) for rhs (T, n) in Hb's dtype, after :meth:`factor`."""
        G, m, b, R, A = self.G, self.m, self.b, self.R, self._addr
        r = np.zeros((G * self.g, self.n), self.dtype)
        r[:self.T] = rhs
        r = r.reshape(G, b)
        cb = G - 1 - m
        Yt = np.zeros((m + 1, b), self.dtype)
        Yt[:m] = r[:m]
        Yb = np.zeros((cb + 1, b), self.dtype)
        Yb[:cb] = r[G - 1:m:-1][:, self.perm]  # the bottom half in reversed frame order
        in_two(lambda: self._sweep(Yt, A["Lt"], A["Xt"], True), lambda: self._sweep(Yb, A["Lb"], A["Xb"], True))
        v, u = r[m].copy(), np.zeros(b, self.dtype)
        R.gemv_at(b, b, -1.0, A["Xt"][-1], R.addr(Yt[m - 1]), 1.0, R.addr(v), trans=True)
        R.gemv_at(b, b, 1.0, A["Xb"][-1], R.addr(Yb[cb - 1]), 0.0, R.addr(u), trans=True)
        v -= u[self.perm]
        R.trsv_lower(self.Lm, v)
        R.trsv_lower(self.Lm, v, trans=True)
        Yt[m], Yb[cb] = v, v[self.perm]
        in_two(lambda: self._sweep(Yt, A["Lt"], A["Xt"], False), lambda: self._sweep(Yb, A["Lb"], A["Xb"], False))
        x = np.empty((G, b), self.dtype)
        x[:m + 1] = Yt
        x[m + 1:] = Yb[cb - 1::-1][:, self.perm]
        return x.reshape(-1, self.n)[:self.T]


def split_factor(Hb: np.ndarray, group: int = 3) -> Optional[SplitBlockTri]:
    """A :class:`SplitBlockTri` for Hb when Hb is long enough and SciPy's OpenBLAS is reachable through ctypes,
    whatever the thread count (:func:`set_halves` decides only whether its halves run at once); None otherwise
    (the caller keeps the one-ended factor)."""
    if Hb.shape[0] < max(MIN_FRAMES, 3 * group):  # the split needs 3 super-blocks
        return None
    from ..core.openblas import routines

    R = routines(Hb.dtype)
    return SplitBlockTri(Hb, R, group) if R is not None else None


__all__ = ["MIN_FRAMES", "SplitBlockTri", "halves", "in_two", "set_halves", "split_factor"]
