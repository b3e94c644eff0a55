"""SciPy's OpenBLAS ``?potrf`` / ``?trsm`` / ``?syrk`` / ``?trsv`` / ``?gemv`` in place on sub-matrices, via ctypes.

Why: the two-thread factorisation (``optim/blocktri_split.py``, issue 22: the second core) eliminates the
block-tridiagonal band from both ends at once, one half per Python thread. SciPy's f2py wrappers
(:mod:`.lapack`) hold the GIL during the call (measured in round 5: a Python thread beside a loop of
``spotrf``/``strsm``/``ssyrk`` got 0.04 s of CPU while the loop ran 0.15–0.32 s), so two threads calling them
run one after the other; ctypes releases the GIL for the call. The same Fortran entry points of the same
library are called with the sub-matrix's first element and the parent's leading dimension, so nothing is
copied either. OpenBLAS packs its operands into its own buffers whatever the leading dimension, so the results
equal the wrappers' bit for bit (``tests/core/test_openblas.py``).

:func:`routines` returns None where the library or its symbols are not found (another SciPy build): the
caller then uses the f2py wrappers.
"""
from __future__ import annotations

import ctypes
import functools
from typing import Optional

import numpy as np

_C = {c: ctypes.c_char(c.encode()) for c in "LUNT"}
_CH = {c: ctypes.byref(v) for c, v in _C.items()}
_V = ctypes.c_void_p


class _Args:
    """Cached ``byref`` integers and scalars: BLAS reads them, never writes them, and building them per call
    cost more than a 225-row ``trsv`` (each ctypes object ~2 µs, an array's address ~5 µs here)."""

    def __init__(self, scalar):
        self.scalar, self.ints, self.scalars = scalar, {}, {}

    def i(self, n: int):
        r = self.ints.get(n)
        if r is None:
            c = ctypes.c_int(n)
            r = self.ints[n] = (c, ctypes.byref(c))
        return r[1]

    def s(self, v: float):
        r = self.scalars.get(v)
        if r is None:
            c = self.scalar(v)
            r = self.scalars[v] = (c, ctypes.byref(c))
        return r[1]


class Routines:
    """``potrf``, ``trsm``, ``syrk``, ``trsv``, ``gemv`` for one precision ('s' float32, 'd' float64).

    The array methods check their Fortran-ordered operands; the ``*_at`` methods take element addresses
    (``addr``) and leading dimensions, for a caller that computed them once (``optim/blocktri_split.py``)."""

    def __init__(self, lib, prefix: str, p: str, dtype):
        self.dtype = np.dtype(dtype)
        self.itemsize = self.dtype.itemsize
        self.scalar = ctypes.c_float if p == "s" else ctypes.c_double
        self.a = _Args(self.scalar)
        self._potrf = getattr(lib, f"{prefix}{p}potrf_")
        self._trsm = getattr(lib, f"{prefix}{p}trsm_")
        self._syrk = getattr(lib, f"{prefix}{p}syrk_")
        self._trsv = getattr(lib, f"{prefix}{p}trsv_")
        self._gemv = getattr(lib, f"{prefix}{p}gemv_")
        for f in (self._potrf, self._trsm, self._syrk, self._trsv, self._gemv):
            f.restype = None

    @staticmethod
    def addr(a: np.ndarray) -> int:
        return a.ctypes.data

    def _at(self, a: np.ndarray, r: int, c: int) -> int:
        """Address of element (r, c) of the Fortran-ordered 2-D array a."""
        return a.ctypes.data + (c * a.shape[0] + r) * self.itemsize

    @staticmethod
    def _check(a: np.ndarray, dtype) -> None:
        if a.dtype != dtype or a.ndim != 2 or not a.flags.f_contiguous:
            raise ValueError("expected a Fortran-ordered 2-D array of the routines' dtype")

    # ---- by address --------------------------------------------------------------------------------
    def potrf_at(self, n: int, a: int, lda: int) -> int:
        info = ctypes.c_int(0)
        self._potrf(_CH["L"], self.a.i(n), _V(a), self.a.i(lda), ctypes.byref(info))
        return info.value

    def trsm_at(self, m: int, ncols: int, L: int, ldl: int, B: int, ldb: int) -> None:
        """``B (m×ncols) ← L⁻¹ B``, L lower-triangular non-unit."""
        self._trsm(_CH["L"], _CH["L"], _CH["N"], _CH["N"], self.a.i(m), self.a.i(ncols), self.a.s(1.0), _V(L),
                   self.a.i(ldl), _V(B), self.a.i(ldb))

    def syrk_at(self, alpha: float, ncols: int, k: int, A: int, lda: int, C: int, ldc: int) -> None:
        """``C (ncols²) ← C + alpha · AᵀA`` (lower triangle), A k×ncols."""
        self._syrk(_CH["L"], _CH["T"], self.a.i(ncols), self.a.i(k), self.a.s(alpha), _V(A), self.a.i(lda),
                   self.a.s(1.0), _V(C), self.a.i(ldc))

    def trsv_at(self, n: int, L: int, x: int, trans: bool = False) -> None:
        """``x ← L⁻¹ x`` (``L⁻ᵀ x``), L n×n lower-triangular with leading dimension n, x contiguous."""
        self._trsv(_CH["L"], _CH["T" if trans else "N"], _CH["N"], self.a.i(n), _V(L), self.a.i(n), _V(x),
                   self.a.i(1))

    def gemv_at(self, m: int, n: int, alpha: float, A: int, x: int, beta: float, y: int, trans: bool = False):
        """``y ← alpha·A x + beta·y`` (``Aᵀ x`` with ``trans``), A m×n with leading dimension m."""
        self._gemv(_CH["T" if trans else "N"], self.a.i(m), self.a.i(n), self.a.s(alpha), _V(A), self.a.i(m),
                   _V(x), self.a.i(1), self.a.s(beta), _V(y), self.a.i(1))

    # ---- on arrays (checked) -----------------------------------------------------------------------
    def potrf_lower(self, a: np.ndarray, n: int) -> int:
        """Cholesky of the leading n×n block of a in place (lower triangle); LAPACK's info (0: done)."""
        self._check(a, self.dtype)
        return self.potrf_at(n, a.ctypes.data, a.shape[0])

    def trsm_lower(self, L: np.ndarray, r0: int, B: np.ndarray, br: int, bc: int, m: int, ncols: int) -> None:
        """``B[br:br+m, bc:bc+ncols] ← L[r0:r0+m, r0:r0+m]⁻¹ B[...]`` in place (L lower-triangular, non-unit)."""
        self._check(L, self.dtype)
        self._check(B, self.dtype)
        self.trsm_at(m, ncols, self._at(L, r0, r0), L.shape[0], self._at(B, br, bc), B.shape[0])

    def syrk_lower_t(self, alpha: float, A: np.ndarray, ar: int, k: int, ncols: int, C: np.ndarray) -> None:
        """``C[:ncols, :ncols] ← C + alpha · AsᵀAs`` (lower triangle) for ``As = A[ar:ar+k, :ncols]``, in place."""
        self._check(A, self.dtype)
        self._check(C, self.dtype)
        self.syrk_at(alpha, ncols, k, self._at(A, ar, 0), A.shape[0], C.ctypes.data, C.shape[0])

    def trsv_lower(self, L: np.ndarray, x: np.ndarray, trans: bool = False) -> None:
        """``x ← L⁻¹ x`` (or ``L⁻ᵀ x``) in place, L (m, m) lower-triangular Fortran-ordered, x contiguous (m,)."""
        self._check(L, self.dtype)
        if x.dtype != self.dtype or x.ndim != 1 or not x.flags.c_contiguous or x.shape[0] != L.shape[0]:
            raise ValueError("expected a contiguous vector of L's size and dtype")
        self.trsv_at(L.shape[0], L.ctypes.data, x.ctypes.data, trans)

    def gemv(self, alpha: float, A: np.ndarray, x: np.ndarray, beta: float, y: np.ndarray, trans: bool = False) -> None:
        """``y ← alpha·A x + beta·y`` (``Aᵀ x`` with ``trans``) in place; A Fortran-ordered, x and y contiguous.

        Why not NumPy's ``@``: NumPy's own OpenBLAS runs one thread per core unless told otherwise, and two
        solver threads each starting two BLAS threads on 225×225 products fight for the same cores."""
        self._check(A, self.dtype)
        m, n = A.shape
        for v, size in ((x, m if trans else n), (y, n if trans else m)):
            if v.dtype != self.dtype or v.ndim != 1 or not v.flags.c_contiguous or v.shape[0] != size:
                raise ValueError("expected contiguous vectors of A's sizes and dtype")
        self.gemv_at(m, n, alpha, A.ctypes.data, x.ctypes.data, beta, y.ctypes.data, trans)


@functools.lru_cache(maxsize=None)
def _library():
    """(ctypes library, symbol prefix) of the OpenBLAS SciPy's wrappers call, or None."""
    import glob
    import os

    import scipy

    from .lapack import routines as f2py_routines

    f2py_routines()  # the wrappers load the library first (its path is the one they use)
    for path in glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs", "*openblas*.so*")):
        if "openblas64" in os.path.basename(path):  # an ILP64 build: 64-bit integers, not these signatures
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_", ""):
            if all(hasattr(lib, f"{prefix}{p}{f}_") for p in "sd" for f in ("potrf", "trsm", "syrk", "trsv", "gemv")):
                return lib, prefix
    return None


def routines(dtype) -> Optional[Routines]:
    """:class:`Routines` for float32 / float64, or None where SciPy's OpenBLAS is not found. One per precision for
    the process, so its cached ctypes arguments (:class:`_Args`) serve every factorisation, not only the one."""
    return _routines(np.dtype(dtype))


@functools.lru_cache(maxsize=None)
def _routines(dt: np.dtype) -> Optional[Routines]:
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        return None
    try:
        found = _library()
    except Exception:  # noqa: BLE001 - any layout problem: the f2py wrappers instead
        return None
    if found is None:
        return None
    return Routines(found[0], found[1], "s" if dt == np.dtype(np.float32) else "d", dt)
