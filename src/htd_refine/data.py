"""Where real data for benchmarks, training and optional tests is found.

Nothing is downloaded and nothing is shipped: the folder is ``$HTD_REFINE_DATA`` or, by
default, ``../shared/data`` beside the checkout (a fresh clone has none; tests that need it
skip with a message saying so).
"""
from __future__ import annotations

import os
from pathlib import Path

ENV = "HTD_REFINE_DATA"
_REPO = Path(__file__).resolve().parents[2]


def data_dir() -> Path:
    """``$HTD_REFINE_DATA``, else ``<repo>/../shared/data``."""
    return Path(os.environ.get(ENV, _REPO.parent / "shared" / "data"))


def missing_message(what: str) -> str:
    return f"{what} not found under {data_dir()} (set {ENV})"


def gvhmr_demo_outputs(root=None) -> list:
    """The real GVHMR outputs ``<root>/hmr_outputs/gvhmr_demo*/hmr4d_results.pt``, sorted (``root``: the data
    folder, default :func:`data_dir`); empty where there are none."""
    return sorted(Path(root if root is not None else data_dir(), "hmr_outputs").glob("gvhmr_demo*/hmr4d_results.pt"))
