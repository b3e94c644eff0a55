"""optim/trials: a trials subclass's own fields, and a public config made a trials one only when asked."""
from dataclasses import dataclass

from htd_refine.optim.trials import as_trials, trial_fields, with_changes


@dataclass
class _Public:
    a: float = 1.0
    b: int = 2


@dataclass
class _Trials(_Public):
    c: object = None
    d: bool = False


def test_trial_fields_are_the_subclass_own_in_order():
    assert trial_fields(_Trials) == ("c", "d")


def test_as_trials_keeps_a_trials_and_copies_a_public_one():
    t = _Trials(a=3.0, c=5)
    assert as_trials(t, _Trials) is t
    p = as_trials(_Public(a=4.0, b=7), _Trials)
    assert type(p) is _Trials and (p.a, p.b, p.c, p.d) == (4.0, 7, None, False)


def test_with_changes_makes_a_trials_only_for_a_trial_field():
    plain = with_changes(_Public(), _Trials, a=9.0)
    assert type(plain) is _Public and plain.a == 9.0
    t = with_changes(_Public(b=5), _Trials, d=True)
    assert type(t) is _Trials and (t.b, t.d) == (5, True)
