"""Where a streaming window's new frames start: their input, moved by the last solved frame's correction.

A window's frames that the previous window solved start at that solution (warm start); its new frames
have no solution yet. Starting them at the bare input leaves the LM to remove, on half the window, the
whole offset between the HMR input and the refined motion (on GVHMR demo 1 a window's energy starts 6x
above its optimum). That offset changes slowly, so the last solved frame's correction is a good guess for
the frames after it.

Measured (``benchmarks/stream_ab.py --input``, docs/long.md, round 7): on GVHMR demo 1 the windows after the
first start 1.0-1.5x above their optimum instead of 6x and take 2-9 LM steps instead of 5-15; the streamed
joints move by 0.18 mm on average (1.4 mm at most; demo 2: 0.19 / 3.0 mm), reprojection and jitter equal to
0.1 %. On the bench pool (random per-frame init noise, no steady offset) the step counts and the stream /
offline ratios are unchanged. Not kept: the mean correction of the last 4 or 8 solved frames (better on demo
1, worse on demo 2) and corrections composed as rotations (the same start away from angles near π, where a
rotation-vector round trip re-parametrises the input and one window fell into a worse minimum).
"""
from __future__ import annotations

import numpy as np


def carry_correction(warm: dict, raw_last: dict, sol_last: dict, start: int) -> dict:
    """``warm`` (name -> (T, d) window arrays) with rows ``start:`` moved by ``sol_last − raw_last``.

    raw_last / sol_last: the last solved frame's input and solution (name -> (d,)). The correction is
    taken in the solver's own coordinates (axis-angle components in rad, root translation in m: the space
    its steps are added in), so no rotation is re-parametrised. Only the LM's starting point moves; the
    energy's prior stays on the input. Returns new float64 arrays.
    """
    out = {k: np.array(v, np.float64) for k, v in warm.items()}
    for key, v in out.items():
        v[start:] += np.asarray(sol_last[key], np.float64) - np.asarray(raw_last[key], np.float64)
    return out


__all__ = ["carry_correction"]
