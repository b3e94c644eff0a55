"""``refine --contact-energy [on|off]`` (issue 21): the soft contact term reaches the LM energy; round 8: on by
default with the LM solver, off with Adam (the term is in the LM energy only), ``off`` switches it off."""
import pytest

from htd_refine.core.errors import InputError
from htd_refine.pipeline.options import options_from_cli
from htd_refine.pipeline.steps import refine_config


def test_contact_energy_is_on_by_default_with_lm_and_off_when_asked():
    on = refine_config(options_from_cli({})).energy.contact
    assert on.active and on.weight == 3000.0 and on.ground_weight == 3e5
    for off in ("off", False):
        assert not refine_config(options_from_cli({"contact_energy": off})).energy.contact.active
    for asked in ("on", True):
        assert refine_config(options_from_cli({"contact_energy": asked})).energy.contact.as_dict() == on.as_dict()


def test_contact_energy_with_adam_is_off_by_default_and_a_clear_error_when_asked():
    assert not refine_config(options_from_cli({"solver": "adam"})).energy.contact.active
    with pytest.raises(InputError, match="--solver lm"):
        refine_config(options_from_cli({"contact_energy": True, "solver": "adam"}))


def test_contact_energy_is_off_in_a_stream_unless_asked():
    assert not refine_config(options_from_cli({"stream": True})).energy.contact.active
    assert refine_config(options_from_cli({"stream": True, "contact_energy": "on"})).energy.contact.active
