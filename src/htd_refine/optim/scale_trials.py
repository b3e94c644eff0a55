"""The scale checks' rejected opt-ins (issue 25, ninth pass), out of the public :class:`ScaleConfig`.

As :mod:`.contact_trials` does for the contact term: each was measured and rejected (docs/benchmark.md, ninth
pass) and stays so that its benchmark and test reproduce the negative. The library reads it with
``getattr(cfg.scale, name, False)``, so a plain :class:`ScaleConfig` behaves as each field's False (off).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from .config import ScaleConfig
from .trials import as_trials, trial_fields


@dataclass
class ScaleTrials(ScaleConfig):
    """:class:`ScaleConfig` plus the rejected opt-ins (module docstring); False: off (as without them)."""

    #: in the skate check, where the feet barely chose (the unscaled run slides less, not clearly) and the two runs'
    #: root paths differ, keep the run nearer the input's root path (:func:`~htd_refine.optim.guard_uncertain.
    #: nearer_input`; no extra solve). Rejected held out on stress seeds 14-15: no clip over a limit removed, two
    #: true x1.38 SLAM layouts dropped (pooled WA-MPJPE 70.1 -> 71.3 mm on seed 15)
    nearer_check: bool = False
    #: on a clip shorter than ``SCALE_LONG_CLIP_S``, decline a keypoint-size scale whose distance from 1 (log) is
    #: below ``spread_z`` standard errors of the estimate's own per-frame spread (:mod:`.scale_spread`); 0: off.
    #: Measured on stress seeds 0-19 (docs/benchmark.md, eleventh pass)
    spread_z: float = 0.0


#: the fields only :class:`ScaleTrials` has
TRIAL_FIELDS = trial_fields(ScaleTrials)


def with_trials(cfg: ScaleConfig, **trials) -> ScaleTrials:
    """``cfg`` as a :class:`ScaleTrials` with ``trials`` set (its other trial fields as ``cfg`` has them, or off)."""
    return replace(as_trials(cfg, ScaleTrials), **trials)


__all__ = ["TRIAL_FIELDS", "ScaleTrials", "with_trials"]
