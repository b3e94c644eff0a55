"""The subject's standing height as users give it (``refine --height M``): the accepted range and its check.

Pure Python, so that the CLI's argument parsing checks a height without importing torch
(:mod:`htd_refine.optim.shape_height` applies it to the body).
"""
from __future__ import annotations

import math

#: standing heights (m) accepted by ``refine --height``: adults and adolescents; the open body's shape space
#: reaches them (its mean is ~1.7 m) but it is built from adult proportions, so a child's height is refused
#: rather than given an adult's proportions at a child's size.
HEIGHT_RANGE_M = (1.2, 2.3)


def check_height(value, what: str = "height") -> float:
    """``value`` as a standing height in metres, or ValueError saying the accepted range."""
    try:
        h = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected the subject's standing height in metres, got {value!r}") from None
    lo, hi = HEIGHT_RANGE_M
    if not math.isfinite(h) or not (lo <= h <= hi):
        raise ValueError(f"{what}: {value!r} is not a plausible standing height; give metres in [{lo}, {hi}] "
                         "(e.g. 1.75)")
    return h
