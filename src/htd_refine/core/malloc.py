"""Keep freed heap memory for reuse instead of handing it back to the kernel (glibc only).

A refine allocates and frees the same large arrays again and again (each Gauss–Newton system's Jacobian
blocks and band: tens of MB at 1,000 frames). glibc serves blocks over its mmap threshold with fresh ``mmap``
pages and unmaps them on free, so every reuse pays the kernel's page faults and zero-filling again: on the
1,000-frame walk about 300k minor faults and 0.5 s of system time. With mmap off (``M_MMAP_MAX`` 0) and no
trimming (``M_TRIM_THRESHOLD``) the freed blocks stay in the heap and are reused: half the faults, the
same peak memory within a few percent, the same numbers (memory placement changes no arithmetic).
Process-wide, so only the command line calls it (:func:`htd_refine.cli.main` for torch commands).
"""
from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4


def keep_freed_memory() -> bool:
    """Ask glibc's malloc to keep freed memory (see the module docstring); False where there is no glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others: no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = mallopt(M_MMAP_MAX, 0) == 1
    return bool(mallopt(M_TRIM_THRESHOLD, 2**31 - 1) == 1 and ok)


__all__ = ["keep_freed_memory"]
