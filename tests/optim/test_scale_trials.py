"""optim/scale_trials: the scale checks' rejected opt-in lives outside the public ScaleConfig."""
from dataclasses import fields, replace

from htd_refine.optim.config import ScaleConfig
from htd_refine.optim.scale_trials import TRIAL_FIELDS, ScaleTrials, with_trials


def test_the_rejected_nearer_check_is_a_trial_field_only():
    assert "nearer_check" not in {f.name for f in fields(ScaleConfig)}
    assert TRIAL_FIELDS == ("nearer_check", "spread_z") and ScaleTrials().nearer_check is False
    assert "spread_z" not in {f.name for f in fields(ScaleConfig)} and ScaleTrials().spread_z == 0.0
    cfg = replace(ScaleConfig(), skate_check=False, mode="layout")
    t = with_trials(cfg, nearer_check=True)
    assert isinstance(t, ScaleConfig) and t.nearer_check and not t.skate_check
    assert getattr(cfg, "nearer_check", False) is False  # how scale_check reads it from a plain ScaleConfig
