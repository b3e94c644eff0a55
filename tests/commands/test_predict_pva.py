"""predict-pva on a bad keypoints file (commands/predict_pva.py): text, bytes and object fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import pytest

from tests.helpers.bad_inputs import (
    BAD_VALUES,
    T,
    case_decorator,
    run_case,
    write_keypoints,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


# text, bytes and object arrays where numbers belong
for _vk, _make in BAD_VALUES.items():
    for _field, _shape in (("kp2d", (T, 17, 3)), ("K", (3, 3)), ("fps", ())):
        def _mk(field, shape, make):
            def build(tmp, m):
                k = write_keypoints(tmp, **{field: make(shape)})
                return ["predict-pva", k, "-o", tmp / "c.npz"], [k, field], tmp / "c.npz"
            return build
        CASES[f"predict-pva-{_field}-{_vk}"] = _mk(_field, _shape, _make)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
