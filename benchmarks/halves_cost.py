"""What the solver's two-ended order costs on one thread, and what the second thread saves (issue 22, round 10).

    PYTHONPATH=src python benchmarks/halves_cost.py [--frames 1000] [--repeats 7]
    PYTHONPATH=src python benchmarks/halves_cost.py --refine [--frames 1000] [--repeats 7]

Since round 10 the block-tridiagonal factor runs from both ends (``optim/blocktri_split.py``) and the
Gauss–Newton assembly in two halves of frames (``optim/gn_halves.py``) whenever the band is long enough, whatever
the thread count, so that one and two threads give the same bits. This measures, in one process and alternately
(the variants in turn in every repeat, so they see the same load):

* the factor + one solve of a random positive definite band the size of the walk's system (T × 75, float32):
  ``one-ended`` (the pre-round-10 one-thread factor), ``in turn`` (the two ends one after the other, one thread),
  ``two threads`` (the two ends at once);
* one Gauss–Newton system ``gn_system`` of the refinement on a T-frame walk (the test problem of
  ``tests/helpers/solver.py``: skeleton body, keypoints, camera velocity / acceleration, jerk): ``chunk loop``
  (the pre-round-10 one-thread assembly), ``in turn``, ``two threads``.

``--refine``: instead, the whole ``pipeline.refine_file`` of the 1,000-frame walk of ``benchmarks/long_refine.py``
(default options: PVA-Net, the LM solve, the contact post-processing; the library imported once, so ``import
torch`` is not in it): ``old order`` (every split off: the one-ended factor, the chunk loop, one body pass, i.e.
main before round 10), ``in turn`` (one thread), ``two threads``; beside the process CPU it prints the **main
thread's** CPU (``time.thread_time``): with a free second core the run's wall cannot be shorter than that, and
the second thread's share (process − main) is what moved off the critical path.

Prints each run's wall and process CPU (all threads), the medians, and whether ``in turn`` and ``two threads`` gave
the same bits. Nothing is asserted (figures of a shared machine: compare the variants of one call only).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--skip-assembly", action="store_true")
    ap.add_argument("--refine", action="store_true", help="the whole refine_file of the walk (see above)")
    a = ap.parse_args(argv)
    if a.refine:
        return _refine(a)
    import numpy as np
    import torch
    from split_solve import random_band

    from htd_refine.optim import blocktri_split, gn_halves
    from htd_refine.optim.blocktri_cpu import CPUBlockTri

    torch.set_num_threads(1)
    Hb = random_band(a.frames, 75)
    rhs = np.random.default_rng(1).standard_normal((a.frames, 75)).astype(np.float32)
    prob = x = None
    if not a.skip_assembly:
        from htd_refine.optim.solver_lm import gn_system
        from tests.helpers.solver import _problem

        prob = _problem(a.frames)
        x = prob.x_init + 0.01 * torch.randn(prob.x_init.shape, dtype=torch.float64,
                                             generator=torch.Generator().manual_seed(0))
    print(f"{a.frames} frames, load {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores, torch {torch.__version__}",
          flush=True)

    def factor_solve(variant):
        blocktri_split.set_halves(2 if variant == "two threads" else 1)
        f = CPUBlockTri(Hb)
        if variant == "one-ended":
            f.split = None
        f.factor(1e-3)
        return f.solve(rhs)

    def system(variant):
        blocktri_split.set_halves(2 if variant == "two threads" else 1)
        saved = gn_halves.MIN_FRAMES
        if variant == "chunk loop":
            gn_halves.MIN_FRAMES = 10 ** 9
        try:
            with torch.no_grad():
                return [t.clone() for t in gn_system(prob, x, matrix_dtype=torch.float32)]
        finally:
            gn_halves.MIN_FRAMES = saved

    jobs = [("factor + solve", factor_solve, ("one-ended", "in turn", "two threads"))]
    if prob is not None:
        jobs.append(("assembly", system, ("chunk loop", "in turn", "two threads")))
    for name, fn, variants in jobs:
        fn(variants[1])  # warm-up (first calls, allocations)
        res = {v: [] for v in variants}
        outs = {}
        for rep in range(a.repeats):
            order = variants if rep % 2 == 0 else variants[::-1]
            line = []
            for v in order:
                outs[v], w, c = _timed(lambda: fn(v))
                res[v].append((w, c))
                line.append(f"{v} {w * 1e3:.0f} ms wall / {c * 1e3:.0f} ms CPU")
            print(f"{name} {rep + 1}: " + "; ".join(line) + f"; load {os.getloadavg()[0]:.1f}", flush=True)
        for v in variants:
            print(f"{name}, {v}: median {statistics.median(r[0] for r in res[v]) * 1e3:.1f} ms wall, "
                  f"{statistics.median(r[1] for r in res[v]) * 1e3:.1f} ms CPU (of {len(res[v])})")
        a_, b_ = outs[variants[1]], outs[variants[2]]
        same = all(np.array_equal(np.asarray(p), np.asarray(q)) for p, q in
                   (zip(a_, b_) if isinstance(a_, list) else [(a_, b_)]))
        print(f"{name}: in turn and two threads give the same bits: {same}", flush=True)
    return 0


def _refine(a) -> int:
    import tempfile

    import numpy as np
    import torch

    from htd_refine.core.malloc import keep_freed_memory

    keep_freed_memory()  # as the CLI sets it
    torch.set_num_threads(1)
    from long_refine import write_inputs

    from htd_refine.optim import blocktri_split, body_halves, gn_halves
    from htd_refine.pipeline import RefineJob, refine_file

    mods = (blocktri_split, gn_halves, body_halves)
    defaults = [m.MIN_FRAMES for m in mods]
    variants = ("old order", "in turn", "two threads")
    res = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        src, _ = write_inputs(a.frames, Path(tmp))
        print(f"refine_file, {a.frames} frames, load {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores, torch "
              f"{torch.__version__}", flush=True)

        def run(v, out):
            for m, d in zip(mods, defaults):
                m.MIN_FRAMES = 10 ** 9 if v == "old order" else d
            blocktri_split.set_halves(2 if v == "two threads" else 1)
            w, c, t = time.perf_counter(), time.process_time(), time.thread_time()
            refine_file(RefineJob(input=src, output=out))
            return time.perf_counter() - w, time.process_time() - c, time.thread_time() - t

        run("in turn", Path(tmp) / "warm.npz")  # first calls, lazy imports, the checkpoint
        for rep in range(a.repeats):
            order = variants if rep % 2 == 0 else variants[::-1]
            line = []
            for v in order:
                w, c, t = run(v, Path(tmp) / f"{v.replace(' ', '_')}.npz")
                res[v].append((w, c, t))
                line.append(f"{v} {w:.2f} s wall / {c:.2f} s CPU ({t:.2f} main thread)")
            print(f"{rep + 1}: " + "; ".join(line) + f"; load {os.getloadavg()[0]:.1f}", flush=True)
        for v in variants:
            med = [statistics.median(r[i] for r in res[v]) for i in range(3)]
            print(f"{v}: median {med[0]:.3f} s wall, {med[1]:.3f} s CPU, {med[2]:.3f} s main thread (of {a.repeats})")
        outs = {v: np.load(Path(tmp) / f"{v.replace(' ', '_')}.npz") for v in variants}
        same = all(np.array_equal(outs["in turn"][k], outs["two threads"][k]) for k in outs["in turn"].files)
        diff = max((float(np.abs(outs["in turn"][k] - outs["old order"][k]).max()) for k in ("joints_world",
                   "feet_world")), default=0.0)
        print(f"in turn and two threads give the same bits: {same}; largest joint/foot change against the old "
              f"order: {diff:.2e} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
