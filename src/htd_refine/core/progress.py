"""Progress reporting for long loops: a tqdm bar on a terminal, a short line every few seconds elsewhere.

Logs, CI and batch workers are not terminals: thousands of carriage-return updates there are
noise, so off a tty :class:`Progress` prints one plain line on stderr every ``every_s`` seconds.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """``Progress(enabled, total, desc)``; after each step either ``update(it, info)`` (iterative
    solvers: the step and its figures) or ``advance(k)`` (counting loops: "n/total units, rate");
    ``close()`` at the end. ``stream``: where the bar and lines go (default stderr).

    it: the 0-based step just done; info: ``{name: number}`` shown next to the bar or in the line,
    or a function returning it (called only when something is shown: reading a GPU value syncs).
    refresh=False: advance the bar without redrawing its numbers (the plain line keeps its clock).
    """

    def __init__(self, enabled: bool, total: int, desc: str, every_s: float = 3.0, unit: str = "it", stream=None):
        self.bar, self.enabled, self.desc, self.every = None, enabled, desc, every_s
        self.total, self.unit, self.n = total, unit, 0
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.last = self.t0 - every_s  # the first step is shown at once
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, leave=False, file=self.stream)

    def update(self, it: int, info: dict, refresh: bool = True) -> None:
        if not self.enabled:
            return
        values = info if not callable(info) else None
        if self.bar is not None:
            self.bar.update(1)
            if refresh:
                values = values if values is not None else info()
                self.bar.set_postfix({k: f"{v:.3g}" for k, v in values.items()}, refresh=True)
        elif time.perf_counter() - self.last >= self.every:
            self.last = time.perf_counter()
            values = values if values is not None else info()
            print(f"{self.desc}: iteration {it} " + " ".join(f"{k}={v:.3g}" for k, v in values.items()),
                  file=self.stream, flush=True)

    def advance(self, k: int = 1) -> None:
        """Count ``k`` more done; off a tty a line "desc: n/total units (rate units/s)" every period."""
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
        elif self.enabled:
            now = time.perf_counter()
            if now - self.last >= self.every:
                self.last = now
                rate = self.n / max(now - self.t0, 1e-9)
                print(f"{self.desc}: {self.n}/{self.total} {self.unit}s ({rate:.1f} {self.unit}s/s)",
                      file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
