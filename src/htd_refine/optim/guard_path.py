"""Where the refinement moved the world root path and the planted feet do not back the move (issue 25, tenth pass).

The "uncertain" mark of :mod:`.guard_uncertain` needs two runs, and a post-solve check solves a second run only on
a short moving clip whose scale or declined start it checks: a clip whose scale stays 1 (a static camera, or a
start move with no scale) has no second run to disagree with. This check needs none. It compares the refined motion
with the same refined body put back on the input's own world root path (:func:`on_input_path`: the refined world
root translation replaced by the input's, shifted by the mean difference, so only the path's shape differs):

* the refined root path left the input's by more than ``PATH_MOVE_PCT`` of its length
  (:func:`~htd_refine.optim.guard_uncertain.path_disagreement_pct`: rigidly aligned, as RTE aligns a path), and
* on the input's path the refined body's planted feet slide clearly less (below ``1 − PATH_FEET_MARGIN`` × the
  refined motion's; :func:`~htd_refine.optim.scale_skate.sequence_feet_speed`): the one physical judge of a world path
  the input has says the move made the world motion worse, while the keypoints (camera space) were fitted.

Then the run is marked ``uncertain`` with the reason (the motion written is the refined one, exit code 0), as the
two-run mark does. Both thresholds are the two-run mark's (``NEARER_PATH_PCT``, ``UNCERTAIN_SLIDE_MARGIN``), not
tuned here. Only on a short moving clip (:func:`~htd_refine.optim.guard.short_moving`: under ``SCALE_LONG_CLIP_S``,
the camera centre travelling ``STATIC_CAMERA_M`` or more; where the post-solve checks judge by the feet too), so the
real GVHMR demos and every clip of 4 s or more are never looked at. On a static camera the feet were no judge of
the move: on the stress benchmark's dev seeds 0–13 the check flagged 6 static-camera runs, none over a limit, each
refined to well below its init's WA-MPJPE (×0.26–0.46); on moving cameras it flags 14 of 1,512 tasks, 9 of them over
a never-worse limit (docs/benchmark.md, tenth pass).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from .guard_uncertain import NEARER_PATH_PCT, UNCERTAIN_SLIDE_MARGIN, path_disagreement_pct

#: %: the refined root path must leave the input's by more than this (of the input's path length) to be judged
PATH_MOVE_PCT = NEARER_PATH_PCT
#: on the input's path the refined body's planted feet slide below (1 − margin) × the refined motion's: a clear
#: preference of the feet for the input's path
PATH_FEET_MARGIN = UNCERTAIN_SLIDE_MARGIN


def on_input_path(seq_input, seq_refined):
    """``seq_refined`` with its world root translation (world, m) replaced by ``seq_input``'s, shifted by the mean
    world difference: the refined body and pose on the input's path shape and length."""
    ti = np.asarray(seq_input.transl, np.float64)
    tr = np.asarray(seq_refined.transl, np.float64)
    t = ti + (tr - ti).mean(0)
    return seq_refined.replace(transl=t.astype(np.asarray(seq_refined.transl).dtype))


def path_move_check(body, seq_input, seq_refined, path_pct: float = PATH_MOVE_PCT,
                    margin: float = PATH_FEET_MARGIN) -> tuple[Optional[str], dict]:
    """``(reason or None, info)``: whether the refined root path's move away from the input's is one the planted
    feet do not back (module docstring). ``info``: the path move (% of the input's path) and, where it is over
    ``path_pct``, both slides (m/s)."""
    from .scale_skate import sequence_feet_speed

    dev = path_disagreement_pct(body, seq_input, seq_refined)
    info: dict = {"path_from_input_pct": dev}
    if not (np.isfinite(dev) and dev > path_pct):
        return None, info
    v_ref = sequence_feet_speed(body, seq_refined)
    v_in = sequence_feet_speed(body, on_input_path(seq_input, seq_refined))
    info.update(feet_speed_refined_mps=v_ref, feet_speed_on_input_path_mps=v_in)
    if not (np.isfinite(v_ref) and np.isfinite(v_in) and v_in < (1.0 - margin) * v_ref):
        return None, info
    return (f"path_check: the refined root path leaves the input's by {dev:.1f} % of the path and on the input's "
            f"path the planted feet would slide at {v_in:.3f} m/s against {v_ref:.3f} m/s: the feet do not back the "
            "move"), info


__all__ = ["PATH_FEET_MARGIN", "PATH_MOVE_PCT", "on_input_path", "path_move_check"]
