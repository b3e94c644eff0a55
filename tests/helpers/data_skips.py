"""Skips for missing real data: one message naming the file or folder a test needs and how to give it.

A fresh clone has no ``../shared/data``; the tests that need a real file skip (README, "Set-up"). Each reason
names the path under the data folder and the variable that moves it (``HTD_REFINE_DATA``), so a user who
fetched the data (README, "Get the data"; docs/data.md) can see where to put it. ``tests/conftest.py`` fails any
skip whose reason points into the data folder without naming both (:func:`reason_problem`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from htd_refine.data import ENV, data_dir


def needs(*rel: str, what: str = "real data") -> str:
    """The skip reason for ``what`` at ``<data folder>/<rel>`` (each ``rel`` a path or glob below it)."""
    root = data_dir()
    paths = ", ".join(str(root / r) for r in rel) if rel else str(root)
    return f"needs {what}: {paths} (README 'Get the data', docs/data.md; set {ENV} to the data folder)"


def reason_problem(reason: str, root: Optional[Path] = None) -> Optional[str]:
    """Why a skip reason that points into the data folder ``root`` does not say what it needs (None: it does, or
    it is not about the data folder). It must name a path below ``root`` (not only the folder) and ``$ENV``."""
    root = str(data_dir() if root is None else root).rstrip("/")
    if root not in reason and "../shared" not in reason:
        return None
    if ENV not in reason:
        return f"names the data folder but not {ENV}"
    below = reason.split(root + "/", 1)
    if len(below) < 2 or not below[1][:1].strip() or below[1][:1] in ")(,;":
        return f"names the data folder {root} but no file or folder below it"
    return None
