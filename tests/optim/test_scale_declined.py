"""optim/scale_declined: where a declined scale forced the start, the planted feet choose it or no calibration."""
from dataclasses import dataclass, field

import pytest

from htd_refine.optim import RefineConfig, ScaleConfig
from htd_refine.optim.scale_declined import DECLINED_MIN_GAIN, check_declined, declined_start

METRIC = {"reason": "keypoint size (1.300) and image motion (1.010) do not agree", "evidence": {"motion_metric": True}}
OPPOSITE = {"evidence": {"motion_opposite": True}}


@dataclass
class _Res:
    scale: float
    speed: float
    scale_info: dict = field(default_factory=lambda: dict(METRIC))

    def __post_init__(self):
        self.sequence = self  # what sequence_feet_speed is given (patched below)


def _refine_giving(speed):
    calls = []

    def refine(seq, body, cues, cfg):
        calls.append(cfg)
        assert not cfg.scale.calibration  # the second solve is the uncalibrated one
        return _Res(1.0, speed, scale_info={"reason": "disabled", "evidence": {}})

    return refine, calls


CFG = RefineConfig(progress=False)


def test_only_a_declined_scale_that_moved_the_start_is_judged():
    assert declined_start(1.0, METRIC) and declined_start(1.0, OPPOSITE)
    assert not declined_start(1.2, METRIC)  # a scale was applied: scale_check's business
    assert not declined_start(1.0, {"evidence": {}})  # declined, start as without calibration: the same run
    assert not declined_start(1.0, None)
    # a long clip's contrary velocity cue lowers the dead band too (0.15); long clips are not judged by the feet
    assert declined_start(1.0, {"evidence": {"velocity_contradicts": True}})


def test_moving_short_clip_keeps_the_uncalibrated_run_where_its_feet_slide_clearly_less(speeds):
    refine, calls = _refine_giving(0.3 * (1.0 - DECLINED_MIN_GAIN) * 0.9)
    res, info = check_declined(None, object(), None, CFG, _Res(1.0, 0.3), refine, skate=True)
    assert res.scale_info["reason"].startswith("uncalibrated after the solve") and not info["kept"]
    assert info["feet_speed_default_mps"] == 0.3 and len(calls) == 1


def test_about_the_same_slide_keeps_the_default(speeds):
    refine, calls = _refine_giving(0.3 * (1.0 - DECLINED_MIN_GAIN) * 1.1)
    default = _Res(1.0, 0.3)
    res, info = check_declined(None, object(), None, CFG, default, refine, skate=True)
    assert res is default and info["kept"] and len(calls) == 1


def test_no_second_solve_off_a_short_moving_clip_or_with_the_check_off(speeds):
    refine, calls = _refine_giving(0.0)  # the uncalibrated feet would be perfectly still
    off = RefineConfig(progress=False, scale=ScaleConfig(declined_check=False))
    uncal = RefineConfig(progress=False, scale=ScaleConfig(calibration=False))
    for skate, cfg, res in ((False, CFG, _Res(1.0, 0.3)), (True, off, _Res(1.0, 0.3)), (True, uncal, _Res(1.0, 0.3)),
                            (True, CFG, _Res(1.0, 0.3, scale_info={"evidence": {}})), (True, CFG, _Res(1.3, 0.3))):
        out, info = check_declined(None, object(), None, cfg, res, refine, skate=skate)
        assert out is res and info is None
    assert not calls


def test_the_guard_runs_the_check_on_a_real_short_moving_clip(monkeypatch):
    """Wiring, end to end: a 45-frame walk on a moving camera, every declined scale taken as one that forced the
    start; the guard solves twice, measures both slides and keeps the run the rule says."""
    import numpy as np

    import htd_refine.optim.scale_declined as sd
    from htd_refine.bench.cues_sim import simulate_cues
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.bench.scenes import make_scene
    from htd_refine.bench.simulate import MODELS, simulate
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.optim import SolverConfig, refine

    body = SkeletonBody("smplx")
    gt = gt_from_params(body, *synthetic_walk_params(45, 30.0, np.random.default_rng(0)), fps=30.0)
    scene = make_scene("moving", gt.joints[:, 0], gt.coco17, 30.0, np.random.default_rng(10))
    init = simulate(gt, scene, MODELS["tram"](), np.random.default_rng(20), body=body)
    cues, _ = simulate_cues(gt, scene, np.random.default_rng(30))
    monkeypatch.setattr(sd, "declined_start", lambda scale, info: scale == 1.0)
    cfg = RefineConfig(solver=SolverConfig(iters=15), progress=False)
    res = refine(init, body, cues, cfg)
    if res.scale != 1.0:
        pytest.skip(f"the calibration applied x{res.scale:.3f} here; the check is for declined scales")
    info = res.guard["declined_check"]
    v_d, v_1 = info["feet_speed_default_mps"], info["feet_speed_uncalibrated_mps"]
    assert np.isfinite(v_d) and np.isfinite(v_1) and v_d > 0 and v_1 > 0
    switched = str(res.scale_info.get("reason", "")).startswith("uncalibrated after the solve")
    assert switched == (v_1 < (1.0 - DECLINED_MIN_GAIN) * v_d) == (not info["kept"])
    off = refine(init, body, cues, RefineConfig(solver=SolverConfig(iters=15), progress=False,
                                                scale=ScaleConfig(declined_check=False)))
    assert "declined_check" not in off.guard
