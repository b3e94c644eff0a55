"""The local backend: N long-lived worker processes (spawn), one item at a time each.

Not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies, the whole pool is
broken and it cannot tell which item killed it. Here the driver knows what each worker holds;
a worker that dies (killed, out of memory, a crash in native code) costs only its item one
attempt: the item is queued again (at most ``retries`` times) and a fresh worker replaces it.

Workers ignore SIGINT; on Ctrl-C (or SIGTERM/SIGHUP, see :func:`htd_refine.batch.run.signals_interrupt`)
the driver terminates them and removes their temporary files (outputs are written to a temporary
name and renamed, so none is ever half-written).

Workers die with their driver, however it ends (SIGKILL included): on Linux the kernel sends them
SIGTERM when the driver goes (``PR_SET_PDEATHSIG``), and on every system a thread in each worker
watches the driver's PID (the parent-death check also covers a driver that died while the worker
started). A worker that gets SIGTERM removes its own temporaries and exits at once, quietly
(no ``BrokenPipeError`` traceback from a result it can no longer send).
"""
from __future__ import annotations

import collections
import multiprocessing as mp
import os
import signal
import sys
import threading
from multiprocessing.connection import wait
from typing import Callable

from ..io.atomic import remove_stale_temporaries

#: Seconds between two looks of a worker at its driver's PID (the fallback where there is no PDEATHSIG).
PARENT_POLL_S = 0.5
_current: dict = {}  # in a worker: the output it is writing


def _die(code: int) -> None:
    """In a worker: remove this process's temporaries for the current item, exit now (no cleanup handlers)."""
    out = _current.get("output")
    if out:
        remove_stale_temporaries(out, pids=[os.getpid()])
    os._exit(code)


def _parent_death_signal(sig: int) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent exits; False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(1, int(sig), 0, 0, 0) == 0  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return False


def _watch_parent(ppid: int) -> None:
    while True:
        if os.getppid() != ppid:
            _die(128 + signal.SIGTERM)
        threading.Event().wait(PARENT_POLL_S)


def _worker_main(conn, ppid: int = 0) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver decides what Ctrl-C means
    signal.signal(signal.SIGTERM, lambda signum, frame: _die(128 + signum))
    _parent_death_signal(signal.SIGTERM)
    if ppid and os.getppid() != ppid:  # the driver died before the line above
        _die(128 + signal.SIGTERM)
    if ppid:
        threading.Thread(target=_watch_parent, args=(ppid,), daemon=True, name="htd-parent-watch").start()
    import torch

    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    from .item import run_item

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the driver is gone
            return
        if task is None:
            return
        _current["output"] = task.get("output")
        row = run_item(task)
        _current.pop("output", None)
        try:
            conn.send(row)
        except (BrokenPipeError, ConnectionError, EOFError, OSError):  # the driver is gone: nobody to tell
            _die(0)


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True)
        self.proc.start()
        child.close()
        self.task = None

    def stop(self, kill: bool = False) -> None:
        if self.proc.is_alive():
            if kill:
                self.proc.terminate()
            else:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
        self.proc.join(timeout=None if not kill else 10)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_local(tasks: list, workers: int, retries: int, on_row: Callable[[dict], None], on_start=None) -> None:
    """Run ``tasks`` (dicts for :func:`~htd_refine.batch.item.run_item`) on ``workers`` processes.

    ``on_row(row)`` gets each finished row in the driver process. A worker's death re-queues its
    item (``retries`` times at most, then the row says the worker died).
    """
    ctx = mp.get_context("spawn")
    queue = collections.deque(dict(t, attempt=1) for t in tasks)
    pool: list[_Worker] = []
    try:
        while queue or any(w.task is not None for w in pool):
            # start workers lazily (never more than there are items left)
            while queue and len(pool) < workers:
                pool.append(_Worker(ctx))
            for w in pool:
                if w.task is None and queue:
                    w.task = queue.popleft()
                    w.conn.send(w.task)
                    if on_start:
                        on_start(w.task)
            busy = [w for w in pool if w.task is not None]
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
            for w in busy:
                row = None
                if w.conn in ready:
                    try:
                        row = w.conn.recv()
                    except (EOFError, OSError):
                        row = None
                if row is not None:
                    w.task = None
                    on_row(row)
                elif w.proc.sentinel in ready or not w.proc.is_alive():
                    task, code = w.task, w.proc.exitcode
                    w.stop(kill=True)
                    pool.remove(w)
                    remove_stale_temporaries(task["output"], pids=[w.proc.pid])
                    if task["attempt"] <= retries:
                        queue.appendleft(dict(task, attempt=task["attempt"] + 1))
                    else:
                        on_row({"input": task["input"], "output": task["output"], "status": "error",
                                "attempts": task["attempt"], "seconds": None,
                                "error": f"the worker died (exit code {code}) on each of {task['attempt']} attempts"})
        for w in pool:
            w.stop()
    except BaseException:  # Ctrl-C or a driver error: no worker or temporary file outlives us
        for w in pool:
            task = w.task
            w.stop(kill=True)
            if task is not None:
                remove_stale_temporaries(task["output"], pids=[w.proc.pid])
        raise
