"""``refine --contact-energy`` (issue 21, round 3): the opt-in soft contact term reaches the LM energy; off by
default."""
import pytest

from htd_refine.core.errors import InputError
from htd_refine.pipeline.options import options_from_cli
from htd_refine.pipeline.steps import refine_config


def test_contact_energy_is_off_by_default_and_on_when_asked():
    assert not refine_config(options_from_cli({})).energy.contact.active
    on = refine_config(options_from_cli({"contact_energy": True})).energy.contact
    assert on.active and on.weight == 3000.0 and on.ground_weight == 3e5


def test_contact_energy_with_adam_is_a_clear_error():
    with pytest.raises(InputError, match="--solver lm"):
        refine_config(options_from_cli({"contact_energy": True, "solver": "adam"}))
