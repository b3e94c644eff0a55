"""core.malloc: freed heap memory is kept for reuse (glibc), and the command line sets it for torch commands."""
import os
import platform
import subprocess
import sys

import pytest

from htd_refine.core.malloc import keep_freed_memory

#: malloc, touch, free and malloc again 64 MB; print the minor page faults of the second
REUSE = """
import ctypes, resource
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes, libc.memset.argtypes = [ctypes.c_void_p], [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
n = 64 << 20
p = libc.malloc(n); libc.memset(p, 1, n); libc.free(p)
f = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
p = libc.malloc(n); libc.memset(p, 1, n)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f)
"""


def _run(prefix: str) -> int:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run([sys.executable, "-c", prefix + REUSE], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return int(out.stdout.split()[-1])


def test_returns_a_bool_everywhere():
    assert isinstance(keep_freed_memory(), bool)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="needs glibc's mallopt")
def test_a_freed_block_is_reused_without_page_faults(tmp_path):
    pages = (64 << 20) // os.sysconf("SC_PAGE_SIZE")
    assert _run("") > pages // 2  # glibc's default: a fresh mmap, every page faulted in again
    assert _run("from htd_refine.core.malloc import keep_freed_memory\nassert keep_freed_memory()\n") < pages // 10
    missing = str(tmp_path / "missing.npz")
    cli = f"from htd_refine.cli import main\nassert main(['refine', {missing!r}, '-o', {missing!r}]) == 2\n"
    assert _run(cli) < pages // 10  # a torch command sets it before its work
