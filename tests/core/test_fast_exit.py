"""core.fast_exit: a finished command skips the interpreter's teardown, but keeps the exit code, the flushed
output and the atexit handlers; it falls back to a normal exit where skipping could lose something."""
import os
import subprocess
import sys

from htd_refine.core.fast_exit import fast_exit_allowed

#: a program that buffers output, registers an atexit handler and an object whose __del__ marks the teardown
PROGRAM = """
import atexit, sys
from htd_refine.core.fast_exit import exit_now
out = sys.argv[1]
class Teardown:
    def __del__(self, _open=open, _path=out + ".teardown"):  # bound now: builtins may be gone at teardown
        _open(_path, "w").write("ran")
keep = Teardown()
atexit.register(lambda: open(out + ".atexit", "w").write("ran"))
import ctypes
ctypes.CDLL(None).printf(b"from C ")  # buffered by the C runtime (stdout is a pipe here)
print("buffered line", end="")
sys.stdout.write(" and more")
{before}
exit_now(3)
print("after exit_now: not reached")
"""


def _run(tmp_path, before: str = "", env: dict = None):
    out = str(tmp_path / "mark")
    e = {k: v for k, v in os.environ.items() if k != "HTD_REFINE_FAST_EXIT"}
    e.update(PYTHONPATH=os.pathsep.join(p for p in sys.path if p), **(env or {}))
    r = subprocess.run([sys.executable, "-c", PROGRAM.format(before=before), out], env=e, capture_output=True,
                       text=True, timeout=120)
    return r, os.path.exists(out + ".atexit"), os.path.exists(out + ".teardown")


def test_exit_code_output_and_atexit_kept_teardown_skipped(tmp_path):
    r, atexit_ran, teardown_ran = _run(tmp_path)
    assert r.returncode == 3, r.stderr[-2000:]
    assert "from C" in r.stdout, r.stdout  # the C runtime's buffer too
    assert "buffered line and more" in r.stdout  # flushed before os._exit
    assert atexit_ran
    assert not teardown_ran  # the module's objects were not finalised: the teardown was skipped


def test_normal_exit_when_turned_off_or_a_thread_is_alive(tmp_path):
    r, atexit_ran, teardown_ran = _run(tmp_path, env={"HTD_REFINE_FAST_EXIT": "0"})
    assert (r.returncode, "buffered line and more" in r.stdout, atexit_ran, teardown_ran) == (3, True, True, True)
    alive = "import threading, time\nthreading.Thread(target=time.sleep, args=(0.5,)).start()"
    (tmp_path / "t").mkdir()
    r, atexit_ran, teardown_ran = _run(tmp_path / "t", alive)
    assert (r.returncode, "buffered line and more" in r.stdout, atexit_ran, teardown_ran) == (3, True, True, True)


def test_not_allowed_under_a_profiler():
    assert fast_exit_allowed() is (sys.gettrace() is None and sys.getprofile() is None
                                   and os.environ.get("HTD_REFINE_FAST_EXIT", "") not in {"0", "off", "no", "false"}
                                   and __import__("threading").active_count() == 1)
    sys.setprofile(lambda *a: None)
    try:
        assert not fast_exit_allowed()
    finally:
        sys.setprofile(None)


def test_the_command_line_exits_fast_only_as_the_program(tmp_path):
    """``python -m htd_refine`` with a torch command: the same exit code and one-line error as before; an
    in-process ``main(argv)`` returns its code (the caller's interpreter goes on)."""
    missing = str(tmp_path / "missing.npz")
    e = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    r = subprocess.run([sys.executable, "-m", "htd_refine", "refine", missing, "-o", str(tmp_path / "o.npz")],
                       env=e, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "missing.npz" in r.stderr and "Traceback" not in r.stderr
    prog = (f"from htd_refine.cli import main\nrc = main(['refine', {missing!r}, '-o', {missing!r}])\n"
            "print('returned', rc)\n")
    r = subprocess.run([sys.executable, "-c", prog], env=e, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip().endswith("returned 2"), r.stderr[-2000:]
