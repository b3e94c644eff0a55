"""Where the input cannot judge the result: how far two candidate answers disagree (issue 25, ninth pass).

The post-solve checks (:mod:`.scale_check`, :mod:`.scale_declined`) solve a short moving clip twice, with the
calibrated layout (or the declined scale's forced start) and without it, and keep one by the planted feet's
slide. Where the two world motions hardly differ the choice does not matter; where they differ by more than the
root-path error the never-worse limit allows, and the judge's margin is thin, the input has not shown which is
right. :func:`path_disagreement_pct` measures the first, with no ground truth: the mean distance between the
two runs' world pelvis paths after a rigid alignment (as RTE aligns a path, no scale), as a percentage of the
kept run's path length.

:func:`uncertain_reason` marks such a run (``guard.status = "uncertain"``, with the reason; the motion written is
the same): the two runs disagree by more than ``UNCERTAIN_PATH_PCT`` and the slide preferred the kept run by less
than ``UNCERTAIN_SLIDE_MARGIN`` (the two runs' planted feet slid within ``1 + margin`` times each other).
``gap=True`` (the guard's, :data:`UNCERTAIN_GAP`, since round 10; the function's own default stays the band alone)
also marks the gap between this band and the check's own margin: the other run's feet slid slower by 10–25 %, so
the check kept the first. On dev stress seed 17 that gap held the false ×1.18–1.23 scales every cue agreed on
(slides ×1.26 and ×1.22 the unscaled runs'). On dev seeds 0–19 it caught 4 unmarked clips over a limit, with 33
false alarms in 2,160 tasks. Held out on seeds 20–21 there was nothing to catch (4 false alarms); on seeds 22–27
it caught 4 of the 5 unmarked clips over a limit of the two-run set, with 7 false alarms in 648 tasks
(docs/benchmark.md, eleventh pass; ``benchmarks/stress_gap_mark.py``).
Only where a check solved two runs, so inputs the checks leave alone (the real GVHMR demos, clips of 4 s or more,
inputs whose scale stays 1) are never marked.
"""
from __future__ import annotations

from typing import Optional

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


#: %: where the two runs' paths differ by more than this and the other run's feet slide less, not clearly (the check
#: kept the first), :func:`nearer_input` takes the run whose root path stays nearer the input's
NEARER_PATH_PCT = 2.0
#: %: the two runs' paths differ by more than this (of the path's length) for the choice to matter
UNCERTAIN_PATH_PCT = 3.0  # chosen on stress seeds 0-7 (benchmarks/stress_anchor.py --summary)
#: the two runs' planted feet slide within (1 + margin) × each other: the feet did not choose
UNCERTAIN_SLIDE_MARGIN = 0.10
#: round 10: the mark also covers the gap between the two checks, where the other run's feet slid slower by more than
#: the margin but not by the check's own 25 % (``uncertain_reason(gap=True)``; the motion written is the same). The
#: rule, committed before any fresh seed (11d3b74), was uninformative on seeds 20/21 (nothing to catch) and held out
#: once more on fresh stress seeds 22-27: unmarked clips over a limit 5 -> 1, 7 false alarms in 648 tasks (1.1 %);
#: docs/benchmark.md, "eleventh pass"
UNCERTAIN_GAP = True

#: per check: (its info key in ``guard``, the slide of the first run, of the alternative)
_CHECKS = (("scale_check", "feet_speed_scaled_mps", "feet_speed_unscaled_mps"),
           ("declined_check", "feet_speed_default_mps", "feet_speed_uncalibrated_mps"))


def nearer_input(body, seq, res, alt, v_res: float, v_alt: float, disagreement_pct: float,
                 path_pct: float = NEARER_PATH_PCT) -> tuple[bool, dict]:
    """``(take alt, info)``: where the check kept ``res``, whether ``alt`` is the better answer after all: the two
    runs disagree by more than ``path_pct`` (% of the path), ``alt``'s planted feet slide less (by less than the
    check's margin, or it would have switched) and ``alt``'s world root path is nearer the input's (``seq``; each
    rigidly aligned onto it, % of its path length). Where the feet barely choose, the input's own path decides:
    the refinement's evidence for moving it that far is thin. ``info`` holds both distances (empty where the rule
    does not look)."""
    if not (np.isfinite(disagreement_pct) and disagreement_pct > path_pct and np.isfinite(v_res)
            and np.isfinite(v_alt) and v_alt < v_res):
        return False, {}
    d_res, d_alt = path_disagreement_pct(body, seq, res.sequence), path_disagreement_pct(body, seq, alt.sequence)
    return bool(d_alt < d_res), {"path_from_input_pct": [d_res, d_alt], "nearer_path_pct": path_pct}


def uncertain_reason(checks: dict, path_pct: float = UNCERTAIN_PATH_PCT,
                     margin: float = UNCERTAIN_SLIDE_MARGIN, gap: bool = False) -> Optional[str]:
    """Why the input could not judge between the post-solve checks' two runs, or None (module docstring).

    ``checks``: ``{"scale_check": info, "declined_check": info}`` as :func:`~htd_refine.optim.guard.guarded_refine`
    records them (either may be None)."""
    for key, first, other in _CHECKS:
        info = checks.get(key) or {}
        p = info.get("path_disagreement_pct")
        v1, v2 = info.get(first), info.get(other)
        if p is None or v1 is None or v2 is None or not (np.isfinite(p) and np.isfinite(v1) and np.isfinite(v2)):
            continue
        kept, lost = (v1, v2) if info.get("kept", True) else (v2, v1)
        # the feet did not choose: the slides within ``margin`` of each other either way; ``gap`` (the eleventh pass's
        # rule, :data:`UNCERTAIN_GAP`): also where the other run's feet slid slower by more, not by the check's margin
        barely = max(kept, lost) < (1.0 + margin) * min(kept, lost)
        if p > path_pct and (barely or (gap and kept > lost / (1.0 + margin))):
            return (f"{key}: its two runs' root paths differ by {p:.1f} % of the path and the planted feet slide at "
                    f"{kept:.3f} m/s against {lost:.3f} m/s: the input does not show which is right")
    return None


__all__ = ["NEARER_PATH_PCT", "UNCERTAIN_GAP", "UNCERTAIN_PATH_PCT", "UNCERTAIN_SLIDE_MARGIN", "nearer_input",
           "path_disagreement_pct", "root_path_m", "uncertain_reason"]
