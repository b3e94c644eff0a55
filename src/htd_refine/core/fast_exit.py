"""End a finished command-line process without the interpreter's teardown (issue 22: start-up and exit cost).

A process that imported torch spends about 0.4 s of CPU after its work is done, in the interpreter's
finalisation: every module's objects freed one by one, torch's C++ static destructors, the garbage collector's
last passes (``python -c "import torch"`` under ``/usr/bin/time``: 1.83–1.96 s of CPU, 1.45–1.54 s with
``os._exit(0)`` at its end; a 1,000-frame refine 0.25–0.63 s less, ``python benchmarks/e2e_ab.py``;
docs/long.md). None of it writes anything: outputs are written and closed atomically before
:func:`htd_refine.cli.main` returns (:mod:`htd_refine.io.atomic`).

:func:`exit_now` keeps what a normal exit does that can matter and skips the rest: it flushes ``stdout`` and
``stderr`` (Python's and the C runtime's), runs the :mod:`atexit` handlers (``logging.shutdown``,
``weakref.finalize`` objects such as ``tempfile.TemporaryDirectory``, multiprocessing's and Ray's shutdowns,
coverage's data file), then calls ``os._exit``. It falls back to the normal ``sys.exit`` where skipping the
teardown could lose something: another Python thread still alive (a normal exit joins non-daemon threads), a
tracer or profiler installed (``python -m cProfile`` writes its report after the program's ``SystemExit``), or
``HTD_REFINE_FAST_EXIT=0``.
Only the command line's own entry points call it (``htd-refine``, ``python -m htd_refine``), never a library
call or an in-process ``main(argv)``.
"""
from __future__ import annotations

import atexit
import os
import sys
import threading

#: environment variable that turns the fast exit off ("0", "off", "no", "false")
ENV = "HTD_REFINE_FAST_EXIT"


def fast_exit_allowed() -> bool:
    """True where :func:`exit_now` may skip the teardown (see the module docstring)."""
    if os.environ.get(ENV, "").strip().lower() in {"0", "off", "no", "false"}:
        return False
    if sys.gettrace() is not None or sys.getprofile() is not None:
        return False
    return threading.active_count() == 1


def _flush() -> bool:
    """Flush stdout and stderr; False if either failed (a closed pipe: let the normal exit report it)."""
    ok = True
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            ok = False
    return ok


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: what C code (a native library's ``printf``) buffered in the C runtime's streams, which
    ``os._exit`` would drop where a normal exit flushes it."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C runtime reachable this way: nothing to flush
        pass


def exit_now(code: int) -> None:
    """Exit the process with ``code``: the atexit handlers run, the interpreter's teardown is skipped where
    :func:`fast_exit_allowed`; otherwise ``sys.exit(code)``. Does not return."""
    code = int(code)
    if not fast_exit_allowed() or not _flush():
        sys.exit(code)
    atexit._run_exitfuncs()  # what a normal exit runs first; a handler's error is printed, as at exit
    _flush()
    _flush_c_stdio()
    os._exit(code)


__all__ = ["ENV", "exit_now", "fast_exit_allowed"]
