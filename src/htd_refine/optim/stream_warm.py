"""Where a streaming window's new frames start: their input, moved by the last solved frame's correction.

A window's frames that the previous window solved start at that solution (warm start); its new frames
have no solution yet. Starting them at the bare input leaves the LM to remove, on half the window, the
whole offset between the HMR input and the refined motion (on GVHMR demo 1 a window's energy starts 6x
above its optimum). That offset changes slowly, so the last solved frame's correction is a good guess for
the frames after it.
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
