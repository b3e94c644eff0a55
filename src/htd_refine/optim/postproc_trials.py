"""The post-processing's rejected opt-ins (issue 21, round 9), out of the public :class:`PostprocConfig`.

Each was measured and rejected (docs/optimizer.md, round 9); it stays so that the benchmarks reproduce the negative
(``benchmarks/feet_heldout.py --postproc-spec release_accel=3.0`` and ``feet_pops_lock.py``'s
``off+release_accel=3.0`` build a :class:`PostprocTrials`). The library reads them with ``getattr(cfg, name, None)``,
so a plain :class:`PostprocConfig` behaves as each field's None (off), and its reports do not list them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .postproc import PostprocConfig
from .trials import trial_fields
from .trials import with_changes as _with_changes


@dataclass
class PostprocTrials(PostprocConfig):
    """:class:`PostprocConfig` plus the rejected opt-ins (module docstring); None: off (as without them)."""

    #: a held or releasing foot's lock target speeds up by at most this (m/s²) below 0.3 m/s
    #: (:func:`~.ground.ramped_lock`; round 9, a negative: held out on seeds 6/7 pops −3 to −9 % but MPJAE, WA- and
    #: PA-MPJPE worse beyond seed noise in four cells)
    release_accel: Optional[float] = None


#: the fields only :class:`PostprocTrials` has
TRIAL_FIELDS = trial_fields(PostprocTrials)


def with_changes(cfg: PostprocConfig, **kw) -> PostprocConfig:
    """``cfg`` with the fields ``kw`` changed: a :class:`PostprocTrials` where one of them is a trial field."""
    return _with_changes(cfg, PostprocTrials, **kw)
