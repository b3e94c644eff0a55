"""The batch manifest: JSON Lines, one row per input, in input order.

Row fields: ``input``, ``output``, ``status`` (``ok`` | ``error`` | ``skipped`` = done by an earlier
run and still valid), ``seconds`` (wall time of the item, including its retries), ``attempts``, the
report's key figures (``frames``, ``fps``, ``cues``, ``iters``, ``scale``, ``energy_initial``,
``energy_final`` (weighted totals), ``contact_frames``, ``refine_s``), and ``error`` (one line, or
null). The file is rewritten atomically (temporary file + rename) as items finish, so a reader,
a crash or Ctrl-C never sees a half-written manifest; an item appears only once it has finished.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

from ..io.atomic import save_text

ROW_KEYS = ("input", "output", "status", "seconds", "attempts", "frames", "fps", "cues", "iters", "scale",
            "energy_initial", "energy_final", "contact_frames", "refine_s", "error", "notes", "guard")


def read_manifest(path) -> list[dict]:
    """Rows of a manifest (unreadable lines are skipped: a manifest from another tool is not an error)."""
    p = Path(path)
    if not p.exists():
        return []
    rows = []
    for line in p.read_text(errors="replace").splitlines():
        try:
            r = json.loads(line)
        except ValueError:
            continue
        if isinstance(r, dict) and "input" in r:
            rows.append(r)
    return rows


class Manifest:
    """Rows keyed by input, written in the batch's input order."""

    def __init__(self, path, order: list[str], min_interval_s: Optional[float] = None):
        self.path = Path(path)
        self.order = list(order)
        self.rows: dict = {}
        # Rewriting is O(rows): for very large batches write at most every few seconds (and at the end).
        self.min_interval_s = (0.0 if len(order) < 2000 else 2.0) if min_interval_s is None else min_interval_s
        self._last = 0.0
        self._dirty = False

    def set(self, row: dict, write: bool = True) -> None:
        """Record a row; write the file now (``write``) unless the last write is too recent."""
        self.rows[row["input"]] = {k: row.get(k) for k in ROW_KEYS}
        self._dirty = True
        if write and time.monotonic() - self._last >= self.min_interval_s:
            self.write()

    def write(self) -> None:
        lines = [json.dumps(self.rows[i]) for i in self.order if i in self.rows]
        save_text(self.path, "".join(line + "\n" for line in lines))
        self._last = time.monotonic()
        self._dirty = False

    def close(self) -> None:
        if self._dirty:
            self.write()
