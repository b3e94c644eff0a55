"""Progress reporting for long loops: a tqdm bar on a terminal, a short line every few seconds elsewhere.

Logs, CI and batch workers are not terminals: thousands of carriage-return updates there are
noise, so off a tty :class:`Progress` prints one plain line on stderr every ``every_s`` seconds.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """``Progress(enabled, total, desc)``; ``update(it, info)`` after each step; ``close()`` at the end.

    it: the 0-based step just done; info: ``{name: number}`` shown next to the bar or in the line,
    or a function returning it (called only when something is shown: reading a GPU value syncs).
    refresh=False: advance the bar without redrawing its numbers (the plain line keeps its clock).
    """

    def __init__(self, enabled: bool, total: int, desc: str, every_s: float = 3.0, unit: str = "it"):
        self.bar, self.enabled, self.desc, self.every = None, enabled, desc, every_s
        self.last = time.perf_counter() - every_s  # the first step is shown at once
        if enabled and sys.stderr.isatty():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, leave=False)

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
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
