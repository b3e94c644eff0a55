"""optim/scale_check: a calibrated layout scale is kept only when the solve's energy says it fits better."""
from dataclasses import dataclass, field

from htd_refine.optim import RefineConfig, ScaleConfig
from htd_refine.optim.scale_check import SCALE_MIN_ENERGY_GAIN, check_scale


@dataclass
class _Res:
    scale: float
    energy: float
    final_before_postproc: dict = field(default_factory=dict)

    def __post_init__(self):
        self.final_before_postproc = {"total": self.energy}


def _refine_giving(energy):
    calls = []

    def refine(seq, body, cues, cfg):
        calls.append(cfg)
        assert not cfg.scale.calibration  # the second solve is the unscaled one
        return _Res(1.0, energy)

    return refine, calls


def test_a_scale_that_lowers_the_energy_clearly_is_kept():
    refine, calls = _refine_giving(1000.0)
    res, info = check_scale(None, None, None, RefineConfig(progress=False), _Res(1.5, 300.0), refine)
    assert res.scale == 1.5 and info["kept"] and len(calls) == 1


def test_a_scale_that_gains_little_is_dropped():
    e1 = 100.0
    refine, _ = _refine_giving(e1)
    scaled = _Res(0.88, e1 * (1.0 - SCALE_MIN_ENERGY_GAIN / 2))
    res, info = check_scale(None, None, None, RefineConfig(progress=False), scaled, refine)
    assert res.scale == 1.0 and not info["kept"], info


def test_no_scale_or_no_calibration_runs_nothing():
    refine, calls = _refine_giving(1.0)
    r = _Res(1.0, 5.0)
    assert check_scale(None, None, None, RefineConfig(progress=False), r, refine) == (r, None)
    off = RefineConfig(progress=False, scale=ScaleConfig(calibration=False))
    r2 = _Res(1.3, 5.0)
    assert check_scale(None, None, None, off, r2, refine) == (r2, None)
    assert not calls


def test_a_scale_both_short_clip_cues_agreed_on_is_kept_without_a_second_solve():
    from htd_refine.optim.scale_check import AGREED_METHOD

    refine, calls = _refine_giving(1.0)  # the unscaled solve would win on energy by far
    agreed = _Res(2.0, 500.0)
    agreed.scale_info = {"method": AGREED_METHOD}
    res, info = check_scale(None, None, None, RefineConfig(progress=False), agreed, refine)
    assert res is agreed and info["kept"] and info["skipped"] and not calls
    alone = _Res(2.0, 500.0)
    alone.scale_info = {"method": "keypoint size"}
    res, info = check_scale(None, None, None, RefineConfig(progress=False), alone, refine)
    assert res.scale == 1.0 and not info["kept"] and len(calls) == 1
