"""Planted feet must not slide: a physical judge of a layout scale on a moving camera (issue 25).

The solve fits camera space (keypoints, velocity cue) under any layout scale; the world path inherits the
scale. On a moving camera a wrong layout scale makes the camera's translation wrong, so a foot that is planted
in the image slides in the world. :func:`planted_feet_speed` measures that slide on a refined motion, with no
ground truth and without the scale itself deciding what is planted:

* a foot point (the toes and heels of :attr:`BodyOutput.feet`) is *planted* in a frame when it is within
  ``STANCE_MARGIN_M`` of the lowest of the four; heights are taken relative to the pelvis, so the choice is
  the same under every layout scale (a rescale about the first camera moves the pelvis, not the limbs);
* over every ``WINDOW``-frame window in which a point stays planted, its world speed; the clip's figure is the
  Geman–McClure mean of those speeds (scale ``SKATE_GM_MPS``: a swing foot wrongly taken as planted, at 2–4
  m/s, counts once, not by its square), mapped back to m/s.

Measured on the stress benchmark (``benchmarks/stress_skate_solve.py``: 45-frame clips, 0.3–1.5 m offsets,
SLAM layouts ×0.5–2), on the refinement with the applied scale against the one without it: the lower slide
picked the run nearer the truth on most tasks, on moving cameras only. About a static camera a layout rescale
moves no camera, only the body along its rays, and the slide says nothing (the runs it preferred there were
worse). How :mod:`.scale_check` uses it: ``SKATE_MIN_GAIN``.
"""
from __future__ import annotations

import numpy as np

#: frames of a window over which a planted point's displacement is taken (0.13 s at 30 fps)
WINDOW = 4
#: m/s: the Geman–McClure scale of a planted point's speed
SKATE_GM_MPS = 0.3
#: m: a foot point within this of the lowest of the four (heights relative to the pelvis) is planted
STANCE_MARGIN_M = 0.03


def planted_windows(pelvis_world: np.ndarray, feet_world: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """(T − window, 4) bool: the windows ``[t, t + window]`` over which each foot point stays planted.

    pelvis_world (T,3) m, feet_world (T,4,3) m (world, y up; :mod:`htd_refine.conventions`)."""
    h = feet_world[..., 1] - pelvis_world[:, None, 1]
    planted = h - h.min(1, keepdims=True) < STANCE_MARGIN_M
    T = planted.shape[0]
    if T <= window:
        return np.zeros((0, planted.shape[1]), bool)
    out = planted[:-window].copy()
    for k in range(1, window + 1):
        out &= planted[k:T - window + k]
    return out


def planted_feet_speed(pelvis_world, feet_world, fps: float, window: int = WINDOW) -> float:
    """m/s: the robust mean world speed of the planted foot points (module docstring); NaN when none is planted
    over a whole window."""
    P = np.asarray(pelvis_world, np.float64)
    F = np.asarray(feet_world, np.float64)
    w = planted_windows(P, F, window)
    if not w.any():
        return float("nan")
    v = np.linalg.norm(F[window:] - F[:-window], axis=-1) * float(fps) / window
    rho = v ** 2 / (v ** 2 + SKATE_GM_MPS ** 2)
    c = float(np.clip(rho[w].mean(), 0.0, 1.0 - 1e-9))
    return SKATE_GM_MPS * float(np.sqrt(c / (1.0 - c)))


def sequence_feet_speed(body, seq) -> float:
    """:func:`planted_feet_speed` of a sequence's world motion (its pelvis and foot points)."""
    from ..body import pose_sequence

    o = pose_sequence(body, seq)
    return planted_feet_speed(o.joints[:, 0].detach().cpu().double().numpy(),
                              o.feet.detach().cpu().double().numpy(), float(seq.fps))


def slides_clearly_less(body, res, alt, gain: float) -> tuple[float, float, bool]:
    """``(v_res, v_alt, alt_wins)``: the planted feet's world speed (m/s) of two refinements' sequences, and whether
    ``alt``'s is below ``(1 − gain) × res``'s (False where either is NaN: nothing to judge by). The post-solve checks'
    rule (:mod:`.scale_check`, :mod:`.scale_declined`)."""
    v_r, v_a = sequence_feet_speed(body, res.sequence), sequence_feet_speed(body, alt.sequence)
    return v_r, v_a, bool(v_r == v_r and v_a == v_a and v_a < (1.0 - gain) * v_r)


__all__ = ["SKATE_GM_MPS", "STANCE_MARGIN_M", "WINDOW", "planted_feet_speed", "planted_windows",
           "sequence_feet_speed", "slides_clearly_less"]
