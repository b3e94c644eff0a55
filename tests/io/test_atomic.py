"""Atomic outputs (io/atomic.py): a write error names the output, nothing non-finite is written, a SIGKILL
mid-write keeps the old output and the next write cleans up.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from tests.helpers.bad_inputs import (
    write_npz,
)


def test_write_error_names_the_output_not_the_temporary(tmp_path):
    from htd_refine.core.errors import OutputError
    from htd_refine.io.atomic import save_text

    target = tmp_path / "x.txt"
    with pytest.raises(OutputError) as e:
        from htd_refine.io.atomic import atomic_path

        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise OSError(28, "No space left on device")
    assert str(target) in str(e.value) and ".htd-" not in str(e.value)
    assert list(tmp_path.iterdir()) == []
    save_text(target, "ok")
    assert target.read_text() == "ok"


def test_non_finite_results_never_written(tmp_path):
    from htd_refine.core.errors import OutputError
    from htd_refine.io.readers import read_input
    from htd_refine.io.validate import check_finite_output
    from htd_refine.io.writers import write_output

    seq = read_input(write_npz(tmp_path))
    seq.transl = seq.transl.copy()
    seq.transl[3, 1] = np.nan
    for to, name in (("bvh", "o.bvh"), ("amass", "o_amass.npz"), ("npz", "o.npz")):
        with pytest.raises(OutputError, match="transl"):
            write_output(tmp_path / name, seq, to=to)
        assert not (tmp_path / name).exists()
    with pytest.raises(OutputError, match=r"'joints_world' at indices \[2\]"):
        check_finite_output(
            tmp_path / "o.npz", "refined motion", joints_world=torch.tensor([[0.0]] * 2 + [[float("inf")]])
        )


def test_sigkill_mid_write_keeps_the_old_output_and_the_next_write_cleans_up(tmp_path):
    import signal
    import time

    out = tmp_path / "o.txt"
    out.write_text("previous")
    code = ("import sys, time\n"
            "from htd_refine.io.atomic import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_text('half')\n"
            "    print('writing', flush=True)\n"
            "    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    left = [f for f in tmp_path.iterdir() if f.name.startswith(".o.txt.htd-")]
    assert len(left) == 1 and out.read_text() == "previous"  # the old output is intact
    time.sleep(0.05)
    from htd_refine.io.atomic import save_text

    save_text(out, "new")
    assert out.read_text() == "new" and sorted(f.name for f in tmp_path.iterdir()) == ["o.txt"]
