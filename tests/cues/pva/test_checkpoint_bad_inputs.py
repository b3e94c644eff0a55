"""refine --pva-model with a bad file (cues/pva/checkpoint.py): pickled code, random bytes, another torch file.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import os

import pytest
import torch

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


@case("pva-model-malicious")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    torch.save({"format": Marker(m)}, bad)
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad], tmp / "o.npz"


@case("pva-model-random-bytes")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    bad.write_bytes(os.urandom(300))
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad], tmp / "o.npz"


@case("pva-model-other-torch-file")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    torch.save({"weights": torch.zeros(3)}, bad)
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad, "PVA-Net"], tmp / "o.npz"


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
