"""The command line's imports without the cyclic garbage collector, then frozen (issue 22: start-up cost).

``import torch`` creates about 170,000 tracked objects and few garbage cycles, yet the collector runs 330
young-generation, 30 middle and 2 full passes during it (0.19–0.22 s of CPU on this 2-core machine, load 9), and
each later full pass walks all of them again (0.11 s of a 1,000-frame refine). :func:`imports_without_gc` turns
the collector off for the imports and then moves every object alive into the permanent generation
(:func:`gc.freeze`), which later passes skip; objects made after it are collected as usual. Nothing is computed
differently. Process-wide, so only :func:`htd_refine.cli.main` uses it, for the commands that import torch.
"""
from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def imports_without_gc():
    """Run the block with the collector off; afterwards freeze what is alive and restore the collector's state."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was:
            gc.enable()


__all__ = ["imports_without_gc"]
