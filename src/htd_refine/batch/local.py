"""The local backend: N long-lived worker processes (spawn), one item at a time each.

Not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies, the whole pool is
broken and it cannot tell which item killed it. Here the driver knows what each worker holds;
a worker that dies (killed, out of memory, a crash in native code) costs only its item one
attempt: the item is queued again (at most ``retries`` times) and a fresh worker replaces it.

Workers ignore SIGINT; on Ctrl-C the driver terminates them and removes their temporary
files (outputs are written to a temporary name and renamed, so none is ever half-written).
"""
from __future__ import annotations

import collections
import multiprocessing as mp
import os
import signal
from multiprocessing.connection import wait
from typing import Callable


def _worker_main(conn) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver decides what Ctrl-C means
    import torch

    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    from .item import run_item

    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(run_item(task))


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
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
                    _remove_temporaries(task["output"])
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
                _remove_temporaries(task["output"])
        raise


def _remove_temporaries(output: str) -> None:
    """Temporary files :func:`htd_refine.io.atomic.atomic_path` left for ``output`` (a killed writer)."""
    d, name = os.path.split(output)
    try:
        for f in os.listdir(d or "."):
            if f.startswith(f".{name}.") and (f.endswith(".npz") or f.endswith(".tmp")):
                try:
                    os.unlink(os.path.join(d, f))
                except OSError:
                    pass
    except OSError:
        pass
