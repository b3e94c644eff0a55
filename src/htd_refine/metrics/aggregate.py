"""Pooling per-frame metric values across sequences (GVHMR style)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["aggregate"]


def aggregate(values: Sequence[np.ndarray], masks: Sequence[np.ndarray | None] | None = None) -> float:
    """Concatenate per-frame values of several sequences, then take the mean.

    Long sequences therefore weigh more, as in GVHMR's evaluation. NaN
    entries mean "no value" (e.g. non-contact pairs of ``foot_sliding``,
    masked keypoints of ``pck``) and are skipped.

    Args:
        values: per-sequence arrays, each with frames on axis 0 (any trailing
            shape, e.g. (T,) or (T-1, 4)).
        masks: optional per-sequence boolean arrays of length ``len(values[i])``
            (True = valid frame); ``None`` entries keep all frames.

    Returns:
        The pooled mean, or NaN if nothing is valid.
    """
    if masks is not None and len(masks) != len(values):
        raise ValueError(f"aggregate: {len(values)} value arrays but {len(masks)} masks")
    kept = []
    for i, v in enumerate(values):
        v = np.asarray(v, dtype=np.float64)
        v = v.reshape(1) if v.ndim == 0 else v
        m = None if masks is None else masks[i]
        if m is not None:
            m = np.asarray(m, dtype=bool)
            if m.shape != (v.shape[0],):
                raise ValueError(f"aggregate: mask {i} has shape {m.shape}, values have {v.shape[0]} frames")
            v = v[m]
        kept.append(v.ravel())
    flat = np.concatenate(kept) if kept else np.empty(0)
    flat = flat[~np.isnan(flat)]
    return float(flat.mean()) if flat.size else float("nan")
