"""export with bad outputs and options (commands/export.py): onto its input or template, bad --fps and fps,
family and length mismatches, an unwritable output; the replaced file's mode kept, stale temporaries cleaned.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from tests.helpers.bad_inputs import (
    T,
    case_decorator,
    npz_fields,
    run_case,
    run_main,
    write_gvhmr,
    write_npz,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("export-onto-template")
def _(tmp, m):
    g = write_gvhmr(tmp / "g")
    return ["export", g, "--to", "gvhmr", "--template", g, "-o", g], [g, "input"], None


@case("export-onto-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["export", p, "--to", "npz", "-o", p], [p, "input"], None


for _fps in ("-30", "0", "nan", "2000"):
    def _mk(fps):
        def build(tmp, m):
            p = write_npz(tmp)
            return ["export", p, "--to", "bvh", "--fps", fps, "-o", tmp / "o.bvh"], ["fps"], tmp / "o.bvh"
        return build
    CASES[f"export-bvh-fps-{_fps}"] = _mk(_fps)


@case("export-family-mismatch-gvhmr")
def _(tmp, m):
    p = write_npz(tmp)  # an SMPL sequence cannot become GVHMR's SMPL-X file
    return ["export", p, "--to", "gvhmr", "-o", tmp / "o.pt"], [p, "family"], tmp / "o.pt"


@case("export-family-mismatch-wham")
def _(tmp, m):
    f = npz_fields(family="smplx")
    p = tmp / "in.npz"
    np.savez(p, **f)
    return ["export", p, "--to", "wham", "-o", tmp / "o.pkl"], [p, "body_pose"], tmp / "o.pkl"


@case("export-template-length-mismatch")
def _(tmp, m):
    f = npz_fields(n=T, family="smplx")
    p = tmp / "in.npz"
    np.savez(p, **f)
    g = write_gvhmr(tmp / "g", n=T + 3)
    return (
        ["export", p, "--to", "gvhmr", "--template", g, "-o", tmp / "o.pt"],
        [g, "smpl_params_global.transl"],
        tmp / "o.pt",
    )


@case("export-bvh-unwritable")
def _(tmp, m):
    p = write_npz(tmp)
    return ["export", p, "--to", "bvh", "-o", "/proc/htd_refine_test.bvh"], ["-o", "/proc"], None


def test_export_keeps_mode_and_cleans_stale_temporaries(tmp_path, capsys):
    p = write_npz(tmp_path)
    out = tmp_path / "o.bvh"
    out.write_text("old")
    os.chmod(out, 0o640)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".o.bvh.htd-{dead.pid}-0123abcd.bvh"
    stale.write_text("left by a killed writer")
    live = tmp_path / f".o.bvh.htd-{os.getpid()}-0123abce.bvh"  # a writer of this process: kept
    live.write_text("in progress")
    rc, err = run_main(["export", p, "--to", "bvh", "-o", out], capsys)
    assert rc == 0, err
    assert out.read_text().startswith("HIERARCHY")
    assert (out.stat().st_mode & 0o777) == 0o640
    assert not stale.exists() and live.exists()
    new = tmp_path / "new.bvh"
    rc, err = run_main(["export", p, "--to", "bvh", "-o", new], capsys)
    mask = os.umask(0)
    os.umask(mask)
    assert (new.stat().st_mode & 0o777) == 0o666 & ~mask


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
