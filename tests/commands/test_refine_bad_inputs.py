"""refine with bad outputs and options (commands/refine.py): -o onto an input, a folder, under a file, unwritable,
--report onto -o or an input, a bad --device.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import pytest

from tests.helpers.bad_inputs import (
    FAST,
    case_decorator,
    run_case,
    write_gvhmr,
    write_npz,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("refine-out-is-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", p, *FAST], [p, "-o", "input"], None


@case("refine-report-is-out")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--report", tmp / "o.npz", *FAST], ["--report", "o.npz"], tmp / "o.npz"


@case("refine-report-is-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--report", p, *FAST], ["--report", p], tmp / "o.npz"


@case("refine-out-is-gvhmr-in-folder")
def _(tmp, m):
    g = write_gvhmr(tmp / "g")
    return ["refine", tmp / "g", "-o", g, *FAST], [g, "input"], None


@case("refine-out-is-folder")
def _(tmp, m):
    p = write_npz(tmp)
    (tmp / "outdir").mkdir()
    return ["refine", p, "-o", tmp / "outdir", *FAST], ["-o", "outdir", "folder"], None


@case("refine-out-under-a-file")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", p / "o.npz", *FAST], ["-o", "is a file"], None


@case("refine-out-unwritable")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", "/proc/htd_refine_test/o.npz", *FAST], ["-o", "/proc", "not writable"], None


@case("refine-device-cudaX")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--device", "cudaX", *FAST], ["--device", "cudaX"], tmp / "o.npz"


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
