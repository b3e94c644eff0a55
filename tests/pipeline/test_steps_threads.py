"""`refine --threads 1|2|auto`: the solver's two-ended factor and two-half assembly, in turn or at once: the same
bits."""
import threading

import numpy as np
import pytest
import torch

from htd_refine.cli import main
from htd_refine.optim import blocktri_split, body_halves, gn_halves
from htd_refine.pipeline import steps
from tests.helpers.selfmade import gvhmr_folder


def test_every_thread_count_gives_the_same_bits(tmp_path, monkeypatch):
    """The halves are chosen by length: one thread runs them in turn (no second thread), two or ``auto`` on two
    cores at once; every output array is equal bit for bit."""
    pt = gvhmr_folder(tmp_path / "run", n=30)
    monkeypatch.setattr(blocktri_split, "MIN_FRAMES", 24)  # let the factor split
    monkeypatch.setattr(gn_halves, "MIN_FRAMES", 16)  # and the assembly
    monkeypatch.setattr(body_halves, "MIN_FRAMES", 16)  # and the energies' body pass
    monkeypatch.setattr(steps, "auto_halves", lambda: 2)  # as on a machine with two free cores
    calls, started = [], []
    real_factor, real_start = blocktri_split.SplitBlockTri.factor, threading.Thread.start
    monkeypatch.setattr(blocktri_split.SplitBlockTri, "factor",
                        lambda self, mu: calls.append("factor") or real_factor(self, mu))
    monkeypatch.setattr(threading.Thread, "start",
                        lambda self: started.append(self.name) or real_start(self))
    out = {}
    for t, halves, torch_threads in (("1", 1, 1), ("2", 2, 2), ("auto", 2, 1)):
        calls.clear()
        started.clear()
        out[t] = tmp_path / f"t{t}.npz"
        assert main(["refine", str(pt), "-o", str(out[t]), "--cues", "none", "--quiet", "--threads", t]) == 0
        assert blocktri_split.halves() == halves and torch.get_num_threads() == torch_threads
        assert "factor" in calls
        assert bool(started) == (halves == 2), started
        torch.set_num_threads(1)
    with np.load(out["1"]) as a:
        for t in ("2", "auto"):
            with np.load(out[t]) as b:
                assert sorted(a.files) == sorted(b.files)
                for k in a.files:
                    assert np.array_equal(a[k], b[k]), (t, k)
                assert np.isfinite(b["joints_world"]).all()


def test_threads_option_parses_auto_and_positive_counts():
    from htd_refine.commands.refine import threads_arg

    assert threads_arg("auto") == "auto" and threads_arg("3") == 3
    for bad in ("0", "-1", "two"):
        with pytest.raises(Exception, match="auto or a positive integer"):
            threads_arg(bad)


def test_batch_items_take_one_thread_for_auto():
    from htd_refine.batch.item import job_for
    from htd_refine.pipeline.options import RefineOptions, RuntimeOptions

    for given, want in (("auto", 1), (2, 2), (1, 1)):
        opts = RefineOptions(runtime=RuntimeOptions(threads=given))
        job = job_for({"input": "a.npz", "output": "b.npz", "options": opts})
        assert job.options.runtime.threads == want


def test_auto_takes_the_second_core_only_where_one_looks_free(monkeypatch):
    import os

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    for load, want in ((0.3, 2), (1.4, 2), (1.6, 1), (3.0, 1)):
        monkeypatch.setattr(os, "getloadavg", lambda load=load: (load, load, load))
        assert steps.auto_halves() == want, load
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert steps.auto_halves() == 1
