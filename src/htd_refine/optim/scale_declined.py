"""A declined scale's forced start must earn its place too: the planted feet judge it (issue 25, eighth pass).

Where a short clip's keypoint size asks for a layout scale and the body's image motion calls the layout
metric (``evidence["motion_metric"]``) or points the other way (``"motion_opposite"``; :mod:`.scale_motion`),
the scale is declined and the size mismatch is taken as the body's depth: the robust start is forced and removes
all of it (:func:`~htd_refine.optim.robust_start.depth_deadband_for`: no dead band). Without any calibration the
start keeps its 30 % depth dead band and runs only when the init is off its keypoints. The two runs differ only
there (a declined scale with a dead band of 0.3 leaves the same pre-processing as no calibration, bit for bit).

On a short clip on a moving camera (:func:`~htd_refine.optim.guard.short_moving`) the depth the start moves
turns with the camera, and a wrong one bends the world path as a wrong layout scale does: feet planted in the
image slide in the world (:mod:`.scale_skate`). :func:`check_declined` refines once more without the
calibration and keeps that run when its planted feet slide slower than ``1 − DECLINED_MIN_GAIN`` times the
default run's. Seen first on held-out stress seeds 5 and 7 (round 7: three clips over a limit whose
uncalibrated run slid 11–36 % less and was better); the threshold was chosen on seeds 0–7
(``benchmarks/stress_declined_solve.py``), then seeds 8 and 9 were run once with and without it
(docs/benchmark.md, eighth pass). Cost: one more solve for each short moving clip whose declined scale forced the
start; none elsewhere (the real GVHMR demos, clips of 4 s or more, static cameras: untouched, bit for bit).
"""
from __future__ import annotations

from dataclasses import replace

#: the uncalibrated run is kept when its planted feet slide slower than (1 − gain) × the default run's. Chosen on
#: stress seeds 0–7 (``benchmarks/stress_declined_solve.py --sweep``; 181 moving-camera tasks whose declined scale
#: forced the start): below ×0.80 the uncalibrated run was better in 7 of 8 (the one worse within the limits, WA
#: ratio 0.50 -> 0.62) and 2 of the 3 clips over a limit came under; between ×0.80 and ×0.85, 2 better and 4 worse.
DECLINED_MIN_GAIN = 0.20


def declined_start(scale: float, scale_info: dict | None) -> bool:
    """Whether a declined scale (``scale`` 1) changed the robust start: its evidence lowered the start's depth dead
    band below the uncalibrated run's (:func:`~htd_refine.optim.robust_start.depth_deadband_for`)."""
    from .robust_start import depth_deadband_for

    if scale != 1.0:
        return False
    return depth_deadband_for((scale_info or {}).get("evidence")) < depth_deadband_for(None)


def check_declined(seq, body, cues, base_config, res, refine, skate: bool = False):
    """``(result, info)``: ``res`` or the refinement without the scale calibration (module docstring).

    ``base_config``: the guard-free configuration ``res`` was made with; ``refine``:
    :func:`htd_refine.optim.refine.refine` (passed in, as in :func:`~htd_refine.optim.scale_check.check_scale`);
    ``skate``: :func:`~htd_refine.optim.guard.short_moving`. ``info`` is None where the check does not run."""
    sc = base_config.scale
    if (not skate or body is None or not sc.calibration or not getattr(sc, "declined_check", True)
            or not declined_start(float(res.scale), getattr(res, "scale_info", None))):
        return res, None
    from .guard_uncertain import path_disagreement_pct
    from .scale_skate import slides_clearly_less

    alt = refine(seq, body, cues, replace(base_config, scale=replace(sc, calibration=False)))
    v_d, v_1, uncalibrated_wins = slides_clearly_less(body, res, alt, DECLINED_MIN_GAIN)
    keep = not uncalibrated_wins
    info = {"feet_speed_default_mps": v_d, "feet_speed_uncalibrated_mps": v_1, "min_gain": DECLINED_MIN_GAIN,
            "kept": bool(keep), "path_disagreement_pct": path_disagreement_pct(body, res.sequence, alt.sequence)}
    if not keep:  # the report says why the start differs from what the scale evidence asked for
        alt.scale_info = {**(getattr(alt, "scale_info", None) or {}), "reason": (
            f"uncalibrated after the solve: the declined scale's start made the planted feet slide at {v_d:.3f} m/s, "
            f"{v_1:.3f} m/s without the calibration (scale_declined.DECLINED_MIN_GAIN)")}
    return (res if keep else alt), info


__all__ = ["DECLINED_MIN_GAIN", "check_declined", "declined_start"]
