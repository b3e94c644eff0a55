"""Benchmark-only configs that carry rejected opt-ins (:mod:`.contact_trials`, :mod:`.postproc_trials`,
:mod:`.scale_trials`).

Each is a dataclass subclass of a public config (``ContactEnergyConfig``, ``PostprocConfig``, ``ScaleConfig``) that
adds the fields which were measured and rejected, so that the benchmarks still reproduce those negatives while the
public config and its reports do not list them. The library reads such a field with ``getattr(cfg, name, off)``: a
plain public config behaves as the field off. The helpers below are the one place that says which fields are the
trials' own and how a public config becomes a trials one.
"""
from __future__ import annotations

from dataclasses import asdict, fields, replace


def trial_fields(trials: type) -> tuple[str, ...]:
    """The fields ``trials`` adds to the public config it subclasses (its direct base), in declaration order."""
    public = {f.name for f in fields(trials.__base__)}
    return tuple(f.name for f in fields(trials) if f.name not in public)


def as_trials(cfg, trials: type):
    """``cfg`` itself when it is a ``trials`` already; else a ``trials`` with ``cfg``'s fields and the trial fields
    at their defaults (off)."""
    return cfg if isinstance(cfg, trials) else trials(**asdict(cfg))


def with_changes(cfg, trials: type, **kw):
    """``cfg`` with the fields ``kw`` changed; made a ``trials`` first only where ``kw`` sets one of its own fields
    (otherwise it keeps its type: a plain public config stays plain)."""
    if set(kw) & set(trial_fields(trials)):
        cfg = as_trials(cfg, trials)
    return replace(cfg, **kw)
