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
