"""Where the input cannot judge the result: how far two candidate answers disagree (issue 25, ninth pass).

The post-solve checks (:mod:`.scale_check`, :mod:`.scale_declined`) solve a short moving clip twice, with the
calibrated layout (or the declined scale's forced start) and without it, and keep one by the planted feet's
slide. Where the two world motions hardly differ the choice does not matter; where they differ by more than the
root-path error the never-worse limit allows, and the judge's margin is thin, the input has not shown which is
right. :func:`path_disagreement_pct` measures the first, with no ground truth: the mean distance between the
two runs' world pelvis paths after a rigid alignment (as RTE aligns a path, no scale), as a percentage of the
kept run's path length.
"""
from __future__ import annotations

import numpy as np


def root_path_m(body, seq) -> np.ndarray:
    """(T,3) m: the world pelvis path of a sequence (world, y up; :mod:`htd_refine.conventions`)."""
    from ..body import pose_sequence

    return pose_sequence(body, seq).joints[:, 0].detach().cpu().double().numpy()


def path_disagreement_pct(body, seq_a, seq_b) -> float:
    """%: the mean distance between the world pelvis paths of ``seq_a`` and ``seq_b``, ``seq_b``'s rigidly aligned
    onto ``seq_a``'s (no scale), over ``seq_a``'s path length; NaN where ``seq_a``'s pelvis does not move or a
    value is not finite."""
    from ..metrics.alignment import align

    a, b = root_path_m(body, seq_a), root_path_m(body, seq_b)
    length = float(np.linalg.norm(np.diff(a, axis=0), axis=-1).sum())
    if not (np.isfinite(a).all() and np.isfinite(b).all() and length > 0):
        return float("nan")
    d = np.linalg.norm(align(b, a, with_scale=False) - a, axis=-1).mean()
    return float(d / length * 100.0)


__all__ = ["path_disagreement_pct", "root_path_m"]
