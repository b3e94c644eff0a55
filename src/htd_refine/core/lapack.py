"""SciPy's BLAS/LAPACK wrappers (``scipy.linalg.blas`` / ``.lapack``) without importing ``scipy.linalg``.

``import scipy.linalg`` costs about 0.3 s of CPU (its ``__init__`` loads every decomposition and SciPy's
array-API layer) where the solver needs four Fortran routines; start-up matters (issue 22: 1,000 frames end
to end in ≤ 3 s). The two f2py extension modules ``scipy/linalg/_fblas`` and ``_flapack`` that
``scipy.linalg.blas`` and ``.lapack`` re-export load on their own in ~15 ms. Where that fails (another
SciPy layout), the public modules are imported instead: the same functions, only slower to reach.
"""
from __future__ import annotations

import functools


def _load_extension(name: str):
    import glob
    import importlib.machinery
    import importlib.util
    import os
    import sys

    import scipy

    full = f"scipy.linalg.{name}"
    if full in sys.modules:
        return sys.modules[full]
    folder = os.path.join(os.path.dirname(scipy.__file__), "linalg")
    suffixes = importlib.machinery.EXTENSION_SUFFIXES
    paths = [p for s in suffixes for p in glob.glob(os.path.join(folder, name + s))]
    if not paths:
        raise ImportError(f"no {name} extension in {folder}")
    loader = importlib.machinery.ExtensionFileLoader(full, paths[0])
    spec = importlib.util.spec_from_file_location(full, paths[0], loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    # registered under its own name, so a later `import scipy.linalg` reuses it rather than loading it again
    sys.modules[full] = mod
    return mod


@functools.lru_cache(maxsize=None)
def routines():
    """(blas, lapack): modules whose attributes are SciPy's f2py wrappers (``strsm``, ``dpotrf``, ...)."""
    try:
        return _load_extension("_fblas"), _load_extension("_flapack")
    except Exception:  # noqa: BLE001 - any layout problem: the public, slower path
        from scipy.linalg import blas, lapack

        return blas, lapack


@functools.lru_cache(maxsize=None)
def _openblas_threads_api():
    """(get, set) of the thread count of the OpenBLAS SciPy's wrappers call, or None where it is not found.

    Its default is one thread per core, and on 225×225 blocks every call then synchronises them: 10× the CPU
    time of one thread on this 2-core machine (``python benchmarks/factor_speed.py`` without OMP_NUM_THREADS)."""
    import ctypes
    import glob
    import os

    import scipy

    routines()  # the wrappers load the library
    libs = glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs", "*openblas*.so*"))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            get, put = getattr(lib, f"{prefix}_get_num_threads", None), getattr(lib, f"{prefix}_set_num_threads", None)
            if get is not None and put is not None:
                get.restype, put.argtypes = ctypes.c_int, (ctypes.c_int,)
                return get, put
    return None


class blas_threads:
    """Run a block with ``n`` OpenBLAS threads in SciPy's BLAS/LAPACK (None or an unknown BLAS: unchanged)."""

    def __init__(self, n):
        self.n, self.prev = n, None

    def __enter__(self):
        api = _openblas_threads_api() if self.n is not None else None
        if api is not None:
            self.prev = api[0]()
            if self.prev != self.n:
                api[1](int(self.n))
        return self

    def __exit__(self, *exc):
        api = _openblas_threads_api() if self.prev is not None else None
        if api is not None and self.prev != self.n:
            api[1](self.prev)
