"""Bad input through the CLI (cli.py): --debug shows the traceback, and the real process exits 2 with one line,
no traceback, nothing changed and no code run.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np

from tests.helpers.bad_inputs import (
    T,
    _evil_wham,
    run_main,
    snapshot,
    write_npz,
)


def test_debug_flag_shows_the_traceback(tmp_path, capsys):
    p = write_npz(tmp_path, R_w2c=np.zeros((T, 3, 3)))
    rc, err = run_main(["--debug", "inspect", p], capsys)
    assert rc == 2 and "Traceback" in err and "R_w2c" in err
    rc, err = run_main(["inspect", p], capsys)
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_exit_code_in_a_subprocess(tmp_path):
    """The real process: exit code 2, one line, no traceback, nothing changed, no code run."""
    p = write_npz(tmp_path)
    marker = tmp_path / "pwned"
    evil = _evil_wham(tmp_path / "w", marker)
    before = snapshot(tmp_path)
    # one process (imports take seconds on a loaded machine): the evil WHAM file first, then -o = input
    code = ("import sys\n"
            "from htd_refine.cli import main\n"
            "rc = main(['inspect', sys.argv[1]])\n"
            "assert rc == 2, rc\n"
            "sys.exit(main(['refine', sys.argv[2], '-o', sys.argv[2]]))\n")
    r = subprocess.run([sys.executable, "-c", code, str(evil), str(p)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 2, r.stderr
    assert "object array" in r.stderr and "is an input" in r.stderr
    assert snapshot(tmp_path) == before and not marker.exists()
