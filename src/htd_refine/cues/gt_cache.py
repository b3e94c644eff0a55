"""Moved to :mod:`htd_refine.bench.gt_cache` (retargeting is the benchmark layer's job).

This name keeps old imports working until every caller uses the new path; it imports the
benchmark layer only when an attribute is used, so importing ``htd_refine.cues`` never does.
"""
from __future__ import annotations

import importlib

_NAMES = ("load_gt_pool", "list_sources", "config_hash", "default_cache_root", "retarget_file", "CACHE_VERSION")


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module("htd_refine.bench.gt_cache"), name)
    raise AttributeError(name)


__all__ = list(_NAMES)
