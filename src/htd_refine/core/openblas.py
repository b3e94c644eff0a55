"""SciPy's OpenBLAS ``?potrf`` / ``?trsm`` / ``?syrk`` / ``?trsv`` called in place on sub-matrices, through ctypes.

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


class Routines:
    """``potrf``, ``trsm``, ``syrk`` for one precision ('s' float32, 'd' float64), on Fortran-ordered arrays."""

    def __init__(self, lib, prefix: str, p: str, dtype):
        self.dtype = np.dtype(dtype)
        self.scalar = ctypes.c_float if p == "s" else ctypes.c_double
        self._potrf = getattr(lib, f"{prefix}{p}potrf_")
        self._trsm = getattr(lib, f"{prefix}{p}trsm_")
        self._syrk = getattr(lib, f"{prefix}{p}syrk_")
        self._trsv = getattr(lib, f"{prefix}{p}trsv_")
        for f in (self._potrf, self._trsm, self._syrk, self._trsv):
            f.restype = None

    def _at(self, a: np.ndarray, r: int, c: int) -> int:
        """Address of element (r, c) of the Fortran-ordered 2-D array a."""
        return a.ctypes.data + (c * a.shape[0] + r) * self.dtype.itemsize

    @staticmethod
    def _check(a: np.ndarray, dtype) -> None:
        if a.dtype != dtype or a.ndim != 2 or not a.flags.f_contiguous:
            raise ValueError("expected a Fortran-ordered 2-D array of the routines' dtype")

    def potrf_lower(self, a: np.ndarray, n: int) -> int:
        """Cholesky of the leading n×n block of a in place (lower triangle); LAPACK's info (0: done)."""
        self._check(a, self.dtype)
        info = ctypes.c_int(0)
        self._potrf(ctypes.byref(_C["L"]), ctypes.byref(ctypes.c_int(n)), ctypes.c_void_p(a.ctypes.data),
                    ctypes.byref(ctypes.c_int(a.shape[0])), ctypes.byref(info))
        return info.value

    def trsm_lower(self, L: np.ndarray, r0: int, B: np.ndarray, br: int, bc: int, m: int, ncols: int) -> None:
        """``B[br:br+m, bc:bc+ncols] ← L[r0:r0+m, r0:r0+m]⁻¹ B[...]`` in place (L lower-triangular, non-unit)."""
        self._check(L, self.dtype)
        self._check(B, self.dtype)
        one = self.scalar(1.0)
        self._trsm(ctypes.byref(_C["L"]), ctypes.byref(_C["L"]), ctypes.byref(_C["N"]), ctypes.byref(_C["N"]),
                   ctypes.byref(ctypes.c_int(m)), ctypes.byref(ctypes.c_int(ncols)), ctypes.byref(one),
                   ctypes.c_void_p(self._at(L, r0, r0)), ctypes.byref(ctypes.c_int(L.shape[0])),
                   ctypes.c_void_p(self._at(B, br, bc)), ctypes.byref(ctypes.c_int(B.shape[0])))

    def syrk_lower_t(self, alpha: float, A: np.ndarray, ar: int, k: int, ncols: int, C: np.ndarray) -> None:
        """``C[:ncols, :ncols] ← C + alpha · AsᵀAs`` (lower triangle) for ``As = A[ar:ar+k, :ncols]``, in place."""
        self._check(A, self.dtype)
        self._check(C, self.dtype)
        self._syrk(ctypes.byref(_C["L"]), ctypes.byref(_C["T"]), ctypes.byref(ctypes.c_int(ncols)),
                   ctypes.byref(ctypes.c_int(k)), ctypes.byref(self.scalar(alpha)),
                   ctypes.c_void_p(self._at(A, ar, 0)), ctypes.byref(ctypes.c_int(A.shape[0])),
                   ctypes.byref(self.scalar(1.0)), ctypes.c_void_p(C.ctypes.data),
                   ctypes.byref(ctypes.c_int(C.shape[0])))

    def trsv_lower(self, L: np.ndarray, x: np.ndarray, trans: bool = False) -> None:
        """``x ← L⁻¹ x`` (or ``L⁻ᵀ x``) in place, L (m, m) lower-triangular Fortran-ordered, x contiguous (m,)."""
        self._check(L, self.dtype)
        if x.dtype != self.dtype or x.ndim != 1 or not x.flags.c_contiguous or x.shape[0] != L.shape[0]:
            raise ValueError("expected a contiguous vector of L's size and dtype")
        self._trsv(ctypes.byref(_C["L"]), ctypes.byref(_C["T" if trans else "N"]), ctypes.byref(_C["N"]),
                   ctypes.byref(ctypes.c_int(L.shape[0])), ctypes.c_void_p(L.ctypes.data),
                   ctypes.byref(ctypes.c_int(L.shape[0])), ctypes.c_void_p(x.ctypes.data),
                   ctypes.byref(ctypes.c_int(1)))


@functools.lru_cache(maxsize=None)
def _library():
    """(ctypes library, symbol prefix) of the OpenBLAS SciPy's wrappers call, or None."""
    import glob
    import os

    import scipy

    from .lapack import routines as f2py_routines

    f2py_routines()  # the wrappers load the library first (its path is the one they use)
    for path in glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs", "*openblas*.so*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        if "64" in os.path.basename(path):  # an ILP64 build: 64-bit integers, not these signatures
            continue
        for prefix in ("scipy_", ""):
            if all(hasattr(lib, f"{prefix}{p}{f}_") for p in "sd" for f in ("potrf", "trsm", "syrk", "trsv")):
                return lib, prefix
    return None


def routines(dtype) -> Optional[Routines]:
    """:class:`Routines` for float32 / float64, or None where SciPy's OpenBLAS is not found."""
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        return None
    try:
        found = _library()
    except Exception:  # noqa: BLE001 - any layout problem: the f2py wrappers instead
        return None
    if found is None:
        return None
    return Routines(found[0], found[1], "s" if dt == np.dtype(np.float32) else "d", dt)
