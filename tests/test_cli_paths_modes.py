"""Options one mode would silently ignore are refused, naming both flags (issue 24, round 6: the seams' sweep).

``--stream --solver adam`` used to run LM without a word; this sweeps the same class of bug over ``--stream``,
``--track all``, the cue modes and the body: ``refine`` and ``batch`` alike exit 2 before reading anything (batch:
no manifest either), the last line names both flags, nothing is written. The combinations each mode honours run
in tests/test_cli_paths_matrix.py (``test_stream_honours_each_refine_flag``). Fast: nothing is refined here.
"""
from __future__ import annotations

import argparse

import numpy as np
import pytest

from htd_refine.cli import main


@pytest.fixture()
def files(tmp_path):
    """An input that is never read (every refusal comes first) and a file to stand for cues / models."""
    src = tmp_path / "in.npz"
    np.savez(src, transl=np.zeros((4, 3), np.float32))
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(1))
    return src, other


REFUSED = [
    (["--stream", "--solver", "adam"], ("--stream", "--solver adam")),
    (["--stream", "--window", "200"], ("--stream", "--window")),
    (["--stream", "--window", "off"], ("--stream", "--window")),
    (["--stream", "--camera-refine", "on"], ("--stream", "--camera-refine on")),
    (["--stream", "--track", "all"], ("--track all", "--stream")),
    (["--track", "all", "--camera-refine", "on"], ("--track all", "--camera-refine on")),
    (["--latency", "0.5"], ("--latency", "--stream")),
    (["--cues", "none", "--cue-gate", "all"], ("--cue-gate", "--cues none")),
    (["--cues", "OTHER", "--cue-gate", "off"], ("--cue-gate", "--cues")),
    (["--cues", "none", "--pva-model", "SHIPPED"], ("--pva-model", "--cues none")),
    (["--coco-regressor", "OTHER"], ("--coco-regressor", "--body skeleton")),
    (["--body-model", "OTHER"], ("--body-model", "--body skeleton")),
]


def _exit(argv, capsys):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse
        rc = e.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("command", ["refine", "batch"])
@pytest.mark.parametrize("extra,flags", REFUSED, ids=[" ".join(e) for e, _ in REFUSED])
def test_an_option_the_mode_would_ignore_is_refused_naming_both_flags(files, tmp_path, capsys, command, extra, flags):
    src, other = files
    from htd_refine.cues.predict import shipped_model_path  # a good model file (a bad one is named first)

    extra = [str(other) if a == "OTHER" else str(shipped_model_path()) if a == "SHIPPED" else a for a in extra]
    out = tmp_path / ("o.npz" if command == "refine" else "out")
    rc, err = _exit([command, src, "-o", out, "--quiet", *extra], capsys)
    assert rc == 2, (extra, err)
    last = err.strip().splitlines()[-1]
    assert all(f in last for f in flags) and "Traceback" not in err, err
    assert not out.exists()


def test_the_same_flags_alone_are_not_refused_by_the_sweep(files):
    """Each refused flag is fine in the mode that uses it (the checks look at the pair, not the flag)."""
    from htd_refine.commands.refine import add_arguments
    from htd_refine.pipeline.options import job_from_cli
    from htd_refine.pipeline.steps import check_options

    src, other = files
    ok = [["--solver", "adam"], ["--window", "200"], ["--camera-refine", "on"], ["--track", "all"],
          ["--stream", "--latency", "0.5"], ["--cue-gate", "all"], ["--cues", "pva", "--pva-model", str(other)],
          ["--cues", "none", "--wo-vel-acc"],
          ["--body", "smpl", "--body-model", str(other), "--coco-regressor", str(other)], ["--stream"]]
    for extra in ok:
        p = argparse.ArgumentParser()
        add_arguments(p)
        job = job_from_cli(vars(p.parse_args([str(src), "-o", "o.npz", *extra])))
        check_options(job.options)  # raises InputError on a refusal
    from htd_refine.core.cue_gates import DEFAULT_CUE_GATE

    assert job.options.solve.latency == 1.0 and job.options.cues.gate == DEFAULT_CUE_GATE  # the defaults, not given
