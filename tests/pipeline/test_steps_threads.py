"""`refine --threads 2`: the solver's factorisation and assembly in two threads, the one-thread answer to rounding."""
import numpy as np

from htd_refine.cli import main
from htd_refine.optim import blocktri_split, gn_halves
from tests.helpers.selfmade import gvhmr_folder


def test_two_threads_split_the_solver_and_agree_with_one(tmp_path, monkeypatch):
    pt = gvhmr_folder(tmp_path / "run", n=30)  # 10 super-blocks: enough for the split factor
    monkeypatch.setattr(gn_halves, "MIN_FRAMES", 16)  # and let the assembly split too
    calls = []
    real_factor, real_in_two = blocktri_split.SplitBlockTri.factor, gn_halves.in_two
    monkeypatch.setattr(blocktri_split.SplitBlockTri, "factor",
                        lambda self, mu: calls.append("factor") or real_factor(self, mu))
    monkeypatch.setattr(gn_halves, "in_two", lambda a, b: calls.append("assemble") or real_in_two(a, b))
    out = {}
    for t in (1, 2):
        out[t] = tmp_path / f"t{t}.npz"
        assert main(["refine", str(pt), "-o", str(out[t]), "--cues", "none", "--quiet", "--threads", str(t)]) == 0
        assert blocktri_split.halves() == t
        assert ("factor" in calls and "assemble" in calls) == (t == 2), calls
    with np.load(out[1]) as a, np.load(out[2]) as b:
        assert sorted(a.files) == sorted(b.files)
        for k in ("joints_world", "feet_world", "transl"):
            assert np.isfinite(b[k]).all()
            assert float(np.abs(a[k] - b[k]).max()) < 1e-4, k  # float32 rounding of the factor, not a new answer
