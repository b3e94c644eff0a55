"""``refine --contact-energy [on|off]`` (issue 21): the opt-in soft contact term reaches the LM energy; off when
not asked (round 8 measured it as the default and kept it opt-in: docs/optimizer.md)."""
import pytest

from htd_refine.core.errors import InputError
from htd_refine.pipeline.options import options_from_cli
from htd_refine.pipeline.steps import refine_config


def test_contact_energy_is_off_by_default_and_on_when_asked():
    assert not refine_config(options_from_cli({})).energy.contact.active
    on = refine_config(options_from_cli({"contact_energy": "on"})).energy.contact
    assert on.active and on.weight == 3000.0 and on.ground_weight == 3e5
    assert refine_config(options_from_cli({"contact_energy": True})).energy.contact.as_dict() == on.as_dict()
    for off in ("off", False):
        assert not refine_config(options_from_cli({"contact_energy": off})).energy.contact.active


def test_contact_energy_with_adam_is_off_by_default_and_a_clear_error_when_asked():
    assert not refine_config(options_from_cli({"solver": "adam"})).energy.contact.active
    with pytest.raises(InputError, match="--solver lm"):
        refine_config(options_from_cli({"contact_energy": True, "solver": "adam"}))


def test_contact_energy_in_a_stream_when_asked():
    assert not refine_config(options_from_cli({"stream": True})).energy.contact.active
    assert refine_config(options_from_cli({"stream": True, "contact_energy": "on"})).energy.contact.active


def test_contact_energy_velocity_is_the_term_without_its_ground_part():
    """``--contact-energy velocity`` (round 10): ``on()`` with ``ground_weight=0``, every other field as ``on()``'s,
    so it is exactly the setting held out as ``on@ground_weight=0.0``."""
    from dataclasses import replace

    vel = refine_config(options_from_cli({"contact_energy": "velocity"})).energy.contact
    on = refine_config(options_from_cli({"contact_energy": "on"})).energy.contact
    assert vel.active and vel.weight == on.weight == 3000.0 and vel.ground_weight == 0.0
    assert vel.as_dict() == replace(on, ground_weight=0.0).as_dict()
    with pytest.raises(InputError, match="--solver lm"):
        refine_config(options_from_cli({"contact_energy": "velocity", "solver": "adam"}))


def test_solve_options_still_take_a_bool():
    """``SolveOptions(contact_energy=True/False)``, the field's type before round 10, means on / off."""
    from dataclasses import replace

    o = options_from_cli({})
    on = refine_config(replace(o, solve=replace(o.solve, contact_energy=True))).energy.contact
    assert on.as_dict() == refine_config(options_from_cli({"contact_energy": "on"})).energy.contact.as_dict()
    assert not refine_config(replace(o, solve=replace(o.solve, contact_energy=False))).energy.contact.active


def test_contact_energy_names_its_values_in_a_bad_one():
    with pytest.raises(InputError, match="off, velocity, on"):
        options_from_cli({"contact_energy": "ground"})
