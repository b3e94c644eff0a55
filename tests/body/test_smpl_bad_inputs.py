"""refine --body-model with a pickled-code model file (body/smpl.py).

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import pickle

import pytest

from tests.helpers.bad_inputs import (
    FAST,
    Marker,
    case_decorator,
    run_case,
    write_npz,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("body-model-pickle")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "SMPL_NEUTRAL.pkl"
    bad.write_bytes(pickle.dumps({"v_template": Marker(m)}, protocol=2))
    return ["refine", src, "-o", tmp / "o.npz", "--body", "smpl", "--body-model", bad, *FAST], [bad], tmp / "o.npz"


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
