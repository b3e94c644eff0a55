"""The batch manifest: JSON Lines, appended to, never truncated; one row per finished item.

Row fields: ``input``, ``output``, ``status`` (``ok`` | ``error`` | ``skipped`` = done by an earlier
run and still valid), ``seconds`` (wall time of the item, including its retries), ``attempts``, the
report's key figures (``frames``, ``fps``, ``cues``, ``iters``, ``scale``, ``energy_initial``,
``energy_final`` (weighted totals), ``contact_frames``, ``refine_s``), ``refine_status`` (refine's
own verdict on the item, where its summary gives one), ``error`` (one line, or null) and
``notes`` (refine's warnings).

* **Appended**: each finished item adds one line (one ``write`` under an exclusive ``flock``, so
  two batches writing into one folder interleave whole lines). Nothing is ever rewritten or
  removed: the rows of an earlier batch, of another batch into the same folder, and lines this
  module cannot read all stay. A line cut by a SIGKILL or a power loss is ended before the next
  row is appended, so it costs only itself.
* **Merged** on reading (:func:`read_manifest`): the last row of an input is its state; rows come
  in the order their inputs first appear. Unreadable lines (not JSON, nested too deeply, longer
  than :data:`MAX_LINE_BYTES`, a row whose ``input`` is not a string) are skipped and counted.
* A rerun appends a ``skipped`` row only for an input whose last row does not already say it is
  done, so rerunning a finished batch leaves the manifest as it was.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Optional

ROW_KEYS = ("input", "output", "status", "seconds", "attempts", "frames", "fps", "cues", "iters", "scale",
            "energy_initial", "energy_final", "contact_frames", "refine_s", "refine_status", "error", "notes")
STATUSES = ("ok", "error", "skipped")
#: A longer line is not a row of ours (a row is well under 4 KiB; notes are capped).
MAX_LINE_BYTES = 1 << 20


def _scalar(v):
    """A JSON scalar (finite number, string, bool, null) or None: what a row's figure may be."""
    if v is None or isinstance(v, (str, bool)):
        return v
    if isinstance(v, int):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    return None


def clean_row(r) -> Optional[dict]:
    """A row of ours from a parsed line, or None (not a dict, no string ``input``, an unknown ``status``).

    Figures that are not JSON scalars become null; ``notes`` keeps its strings.
    """
    if not isinstance(r, dict) or not isinstance(r.get("input"), str) or r.get("status") not in STATUSES:
        return None
    row = {k: _scalar(r.get(k)) for k in ROW_KEYS if k != "notes"}
    if not isinstance(row.get("output"), str):
        row["output"] = None
    notes = r.get("notes")
    row["notes"] = [n for n in notes if isinstance(n, str)][:5] if isinstance(notes, list) else None
    return row


def read_manifest(path, stats: Optional[dict] = None) -> list[dict]:
    """The merged rows of a manifest (see the module docstring); ``stats['skipped_lines']`` counts what was skipped.

    Reads line by line (bounded memory per line); a missing file is an empty manifest.
    """
    p = Path(path)
    rows: dict = {}
    bad = 0
    try:
        f = open(p, "rb")
    except FileNotFoundError:
        f = None
    if f is not None:
        with f:
            while True:
                line = f.readline(MAX_LINE_BYTES + 1)
                if not line:
                    break
                if len(line) > MAX_LINE_BYTES and not line.endswith(b"\n"):
                    bad += 1
                    while line and not line.endswith(b"\n"):  # skip the rest of the long line
                        line = f.readline(MAX_LINE_BYTES)
                    continue
                if not line.strip():
                    continue
                try:
                    row = clean_row(json.loads(line.decode("utf-8", "surrogateescape")))
                except (ValueError, RecursionError, UnicodeError):  # RecursionError: [[[[... 100,000 deep
                    row = None
                if row is None:
                    bad += 1
                    continue
                rows[row["input"]] = row  # the last row wins; a dict keeps the first-seen order
    if stats is not None:
        stats["skipped_lines"] = bad
    return list(rows.values())


def looks_like_manifest(path) -> bool:
    """An existing file we may append to: empty, or JSON Lines (its first non-blank byte opens an object or array)."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096).lstrip()
    except OSError:
        return False
    return not head or head[:1] in (b"{", b"[")


def _append(path: Path, text: str) -> None:
    """Append ``text`` (whole lines) under an exclusive lock, first ending a line a killed writer left open."""
    try:
        _append_locked(path, text.encode("utf-8", "surrogateescape"))
    except OSError as e:
        from ..core.errors import OutputError

        raise OutputError(f"{path}: cannot append to the manifest ({e.strerror or e.__class__.__name__})") from None


def _append_locked(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX)
        except (ImportError, OSError):  # no flock (Windows, some network file systems): O_APPEND alone
            pass
        size = os.fstat(fd).st_size
        if size:
            with open(path, "rb") as r:
                r.seek(size - 1)
                if r.read(1) != b"\n":
                    data = b"\n" + data
        while data:
            n = os.write(fd, data)
            data = data[n:]
    finally:
        os.close(fd)  # releases the lock


class Manifest:
    """This batch's rows, keyed by input (``order``: the batch's input order); each row is appended as it is set."""

    def __init__(self, path, order: list[str], previous: Optional[dict] = None):
        self.path = Path(path)
        self.order = list(order)
        self.rows: dict = {}
        self.previous = dict(previous or {})  # input -> its last row before this batch

    def set(self, row: dict, write: bool = True) -> None:
        """Record a row and append it (``write``; a ``skipped`` row only when the manifest does not already say
        done)."""
        row = {
            k: (row.get(k) if k == "notes" or not isinstance(row.get(k), float) else _scalar(row.get(k)))
            for k in ROW_KEYS
        }
        self.rows[row["input"]] = row
        if not write:
            return
        prev = self.previous.get(row["input"])
        if (
            row["status"] == "skipped"
            and prev
            and prev.get("status") in ("ok", "skipped")
            and prev.get("output") == row["output"]
        ):
            return
        _append(self.path, json.dumps(row, allow_nan=False, default=str) + "\n")

    def close(self) -> None:
        """Nothing buffered: every row was appended when it was set."""
