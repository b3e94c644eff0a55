"""After the solve, a calibrated layout scale must have earned its place: the solve's own energy decides.

The scale calibration (:mod:`.scale`, :mod:`.scale_guard`) accepts a scale s ≠ 1 from evidence taken
*before* the solve (keypoint size, the velocity cue). On short moving clips whose init is off its
keypoints that evidence is ambiguous: a depth offset looks like a layout scale, and a wrong s bends the
world path while the camera-space fit stays good. The solve itself is a judge the input provides: the
paper's energy (reprojection, cue agreement, priors) at the optimum. :func:`check_scale` refines once more
with the calibration off and keeps the rescaled result only when its energy (before post-processing) is
lower than the unscaled one's by more than ``SCALE_MIN_ENERGY_GAIN``. A true SLAM scale leaves the
unscaled layout unable to fit (energies 2–80× higher on the stress clips of benchmarks/scale_candidates.py,
seed 0); a false one gains a few per cent. Not for a short clip's scale that keypoint size and the image
motion agreed on (:mod:`.scale_motion`): there the energy prefers the unscaled layout even for true SLAM
scales (stress seed 0, ×0.54–0.62 layouts on moving cameras: E 776–2,420 unscaled against 1,637–4,406
scaled, WA-MPJPE ratio 1.06–1.34 unscaled against 0.65–1.13 scaled; ``benchmarks/stress_variants.py
--reason disabled --variants default,no_check``), because the offset left after the scale still costs
E_reg; the two cues are independent of that.

On a short clip (under ``SCALE_LONG_CLIP_S``) on a moving camera the check also asks physics
(:mod:`.scale_skate`), for every applied scale, agreed or not: a wrong layout scale moves the camera's
translation off, so feet that are planted in the image slide in the world. The unscaled result is kept when its
planted feet slide slower than ``1 − SKATE_MIN_GAIN`` times the rescaled result's. About a static camera a
rescale moves no camera and the slide says nothing (on the stress seeds the runs it preferred there were worse).
Cost: one more solve for each short moving clip with a scale the two cues agreed on (the energy check already
solved the others). Runs only when a scale was applied, so inputs whose scale stays at 1 (the real GVHMR demos,
exact cameras within the dead band) are untouched, bit for bit, and clips of 4 s or more are judged as before.
"""
from __future__ import annotations

from dataclasses import replace

#: :attr:`~htd_refine.optim.scale.ScaleResult.method` of a short clip's scale that keypoint size and image motion
#: agreed on (:mod:`.scale_motion`): kept without this check
AGREED_METHOD = "keypoint size and motion"
#: The rescaled result is kept when E(s) < (1 − gain) · E(1) (chosen on the stress scenarios' seed 0:
#: false scales gained 2–6 %, true ones ≥ 25 % but one; seed 1 held out).
SCALE_MIN_ENERGY_GAIN = 0.10
#: On a short clip's moving camera the unscaled result is kept when its planted feet slide in the world
#: slower than (1 − gain) × the rescaled result's (:mod:`.scale_skate`). Chosen on stress seeds 0–4 (193 tasks
#: with a scale, 104 on moving cameras; ``benchmarks/stress_skate_solve.py``): the unscaled runs whose feet slid
#: 10–45 % less than the scaled ones' were better (WA-MPJPE) in 11 of 11 below ×0.75 and in 4 of 6 between ×0.75
#: and ×0.90; the two worse, at ×0.86–0.87, were true ×1.37 SLAM layouts (WA ratio 0.26–0.31 -> 0.73–0.84).
SKATE_MIN_GAIN = 0.25


def solve_energy(res) -> float:
    """The weighted total energy of a result before post-processing (NaN when missing)."""
    return float((res.final_before_postproc or {}).get("total", float("nan")))


def check_scale(seq, body, cues, base_config, res, refine, skate: bool = False):
    """``(result, info)``: ``res`` or the refinement without the scale calibration (module docstring).

    ``base_config`` is the guard-free configuration ``res`` was made with; ``refine`` is
    :func:`htd_refine.optim.refine.refine` (passed in: it imports the guard, which imports this).
    ``skate``: judge the scale by the planted feet too (:func:`htd_refine.optim.guard.skate_applies`: a short
    clip on a moving camera, with ``skate_check`` on). ``info`` is None when no scale was applied, else the
    figures of the checks and the choice.
    """
    sc = base_config.scale
    if res.scale == 1.0 or not sc.calibration or not getattr(sc, "energy_check", True):
        return res, None
    agreed = (getattr(res, "scale_info", None) or {}).get("method") == AGREED_METHOD
    skate = bool(skate) and body is not None and getattr(sc, "skate_check", True)
    if agreed and not skate:  # two pre-solve cues agreed
        return res, {"scale": float(res.scale), "kept": True, "skipped": "keypoint size and image motion agree"}
    alt = refine(seq, body, cues, replace(base_config, scale=replace(base_config.scale, calibration=False)))
    info = {"scale": float(res.scale)}
    if body is not None:  # how much the choice matters (:mod:`.guard_uncertain`); decides nothing here
        from .guard_uncertain import path_disagreement_pct

        info["path_disagreement_pct"] = path_disagreement_pct(body, res.sequence, alt.sequence)
    keep = True
    if not agreed:
        e_s, e_1 = solve_energy(res), solve_energy(alt)
        keep = not (e_1 == e_1) or e_s < (1.0 - SCALE_MIN_ENERGY_GAIN) * e_1  # NaN unscaled energy: keep the scale
        info.update(energy_scaled=e_s, energy_unscaled=e_1, min_gain=SCALE_MIN_ENERGY_GAIN)
    if keep and skate:
        from .scale_skate import slides_clearly_less

        # the unscaled world keeps its planted feet clearly stiller: the scale moved the camera's translation off
        v_s, v_1, unscaled_wins = slides_clearly_less(body, res, alt, SKATE_MIN_GAIN)
        keep = not unscaled_wins
        info.update(feet_speed_scaled_mps=v_s, feet_speed_unscaled_mps=v_1, skate_min_gain=SKATE_MIN_GAIN)
        if not keep:  # the report says why the calibrated scale is gone
            alt.scale_info = {**(getattr(alt, "scale_info", None) or {}), "reason": (
                f"dropped after the solve: x{float(res.scale):.3f} made the planted feet slide at {v_s:.3f} m/s, "
                f"{v_1:.3f} m/s without it (scale_check.SKATE_MIN_GAIN)")}
        elif getattr(sc, "nearer_check", False):  # a rejected trial (scale_trials): the input's own path decides
            from .guard_uncertain import nearer_input

            take, extra = nearer_input(body, seq, res, alt, v_s, v_1, info.get("path_disagreement_pct", float("nan")))
            info.update(extra)
            if take:
                keep = False
                alt.scale_info = {**(getattr(alt, "scale_info", None) or {}), "reason": (
                    f"dropped after the solve: without x{float(res.scale):.3f} the planted feet slide a little less "
                    f"({v_1:.3f} against {v_s:.3f} m/s) and the root path stays nearer the input's "
                    "(guard_uncertain.nearer_input)")}
    info["kept"] = bool(keep)
    return (res if keep else alt), info


__all__ = ["AGREED_METHOD", "SCALE_MIN_ENERGY_GAIN", "SKATE_MIN_GAIN", "check_scale", "solve_energy"]
