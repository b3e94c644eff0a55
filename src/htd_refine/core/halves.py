"""Two halves of a computation, one after the other or in two threads: the switch (:func:`set_halves`, set by the
pipeline from ``--threads``) and the runner (:func:`in_two`) shared by the solver's halves
(``optim/blocktri_split.py``, ``gn_halves.py``, ``body_halves.py``) and PVA-Net's windows (``cues/windows.py``).

Whatever the switch, the two halves are the same operations on the same arrays: only whether the second runs in
another thread changes, never a bit of what they compute (issue 22, round 10).
"""
from __future__ import annotations

import threading
from typing import Callable

_halves = 1


def set_halves(n: int) -> int:
    """Run the two halves of the CPU factorisation and of the assembly in ``n`` (1 or 2) threads, process-wide
    like torch's thread count (1: one after the other; the results are the same bits); returns the previous
    value."""
    global _halves
    prev, _halves = _halves, 2 if int(n) >= 2 else 1
    return prev


def halves() -> int:
    return _halves


def in_two(top: Callable[[], object], bottom: Callable[[], object]) -> tuple:
    """``(top(), bottom())``: with two halves allowed (:func:`set_halves`) ``bottom`` runs in a second thread
    (joined before returning, errors re-raised), else after ``top`` in this one. The two must not touch the
    same memory, so the order does not change a bit of what they compute.

    A fresh thread per call, not a pool: a live thread would keep the CLI from its fast exit
    (``core/fast_exit.py``), and starting one costs ~0.1 ms against the ~0.1 s it runs."""
    if _halves < 2:
        a = top()
        return a, bottom()
    out: dict = {}

    def run():
        try:
            out["v"] = bottom()
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            out["e"] = e

    th = threading.Thread(target=run, name="htd-halves-bottom", daemon=True)
    th.start()
    try:
        a = top()
    finally:
        th.join()
    if "e" in out:
        raise out["e"]
    return a, out["v"]


__all__ = ["halves", "in_two", "set_halves"]
