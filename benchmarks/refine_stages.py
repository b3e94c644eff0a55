"""Where the CPU of a 1,000-frame `htd-refine refine` goes: per-stage CPU time, in process (issue 22).

    PYTHONPATH=src python benchmarks/refine_stages.py                 # the long_refine.py walk, 1,000 frames
    PYTHONPATH=src python benchmarks/refine_stages.py --frames 300 --repeats 3

Writes the synthetic walk of ``benchmarks/long_refine.py`` (HMR-like noise, keypoints, so the default
options run the shipped PVA-Net, the LM solver and the contact post-processing), then in this one
process: ``import torch``, the rest of the library's imports, and ``pipeline.refine_file`` (read, cues,
solve, post-processing, write) with default options and one torch thread. Each listed function is
wrapped with a ``time.process_time`` timer (inclusive: a function's time holds its callees'; a function
called from two places is counted once per call); the minimum over ``--repeats`` runs of the whole
``refine_file`` is printed with the stages of that run. CPU time, not wall: on a shared machine it is the
figure that does not grow with other jobs (much). ``--first`` also prints the first run's stages (the
library's lazy imports, the PVA-Net checkpoint's load and torch's first calls are in it: what every
``htd-refine refine`` process pays once), beside the fastest repeat. ``--keep-freed``: glibc keeps freed memory
for reuse, as ``htd-refine`` sets it (:mod:`htd_refine.core.malloc`); the figures are process time (user +
system), so the page faults it saves show. The garbage collector's passes (young / middle / full) and their CPU are
printed for ``import torch`` and for the run shown; ``--freeze-gc`` imports torch as the command line does
(:mod:`htd_refine.core.startup_gc`: the collector off, then what is alive frozen). ``--threads 2``: torch's
threads and the solver's two halves (``optim/blocktri_split.py``, ``gn_halves.py``) as ``--threads 2`` sets them;
each stage's CPU is then the CPU of the threads that ran it (``time.thread_time`` per call, summed; the part in
the second thread printed), and its **wall** time is printed beside it (the gain of the second core, which other
jobs on the machine distort).
"""
from __future__ import annotations

import argparse
import collections
import functools
import importlib
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

#: (module, qualified name, label): the stages timed, in the order printed
STAGES = [
    ("htd_refine.pipeline.run", "read_sequence", "read the input"),
    ("htd_refine.optim.shape", "shape_for_input", "shape estimate (from the 2D keypoints)"),
    ("htd_refine.pipeline.run", "resolve_cues", "PVA-Net cues"),
    ("htd_refine.cues.predict", "run_model", "  of which: the network (sliding windows)"),
    ("htd_refine.optim.guard", "_figures", "guard: the input's figures"),  # and the result's (inside _judge)
    ("htd_refine.optim.guard", "_judge", "guard: the result's figures"),
    ("htd_refine.optim.preprocess", "preprocess", "scale calibration, camera policy, robust start"),
    ("htd_refine.optim.refine", "optimise", "LM solve (optimise)"),
    ("htd_refine.optim.refine", "postprocess_stage", "contact post-processing"),
    ("htd_refine.optim.postproc", "_lock_targets", "  of which: contact detection + lock targets"),
    ("htd_refine.optim.postproc", "contact_ik", "  of which: contact IK (banded LM)"),
    ("htd_refine.pipeline.run", "_write_one", "write the npz and the report"),
    ("htd_refine.optim.solver_lm", "gn_system", "  Gauss-Newton assembly, refinement"),
    ("htd_refine.optim.ik_gn", "IKProblem.system", "  Gauss-Newton assembly, contact IK"),
    ("htd_refine.optim.jacobian", "_skeleton_jacobians", "    of which: point Jacobians"),
    ("htd_refine.optim.banded", "scalar_band_products", "    of which: band products (scalar weights)"),
    ("htd_refine.optim.banded", "band_products", "    of which: band products (per-row weights)"),
    ("htd_refine.optim.blocktri_cpu", "CPUBlockTri.factor", "  block-tridiagonal factorisation"),
    ("htd_refine.optim.blocktri_cpu", "CPUBlockTri.solve", "  triangular solves"),
    ("htd_refine.optim.solver_lm", "Problem.energy", "  energies, refinement (body forward)"),
    ("htd_refine.optim.ik_gn", "IKProblem.energy", "  energies, contact IK"),
    ("htd_refine.optim.lm_memo", "EnergyMemo.grad", "  chord steps' autograd gradients (backward)"),
    ("htd_refine.body.base", "forward_kinematics", "  forward kinematics (inside the above)"),
]


def _wrap(acc, cnt, module: str, qual: str, clock=time.process_time):
    owner = importlib.import_module(module)
    *path, name = qual.split(".")
    for p in path:
        owner = getattr(owner, p)
    f = getattr(owner, name, None)
    if f is None:  # an older tree (e2e A/B of two trees): that stage is not timed
        return

    @functools.wraps(f)
    def timed(*a, **k):
        t, w = clock(), time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[qual, module] += clock() - t
            acc["wall", qual, module] += time.perf_counter() - w
            if threading.current_thread() is not threading.main_thread():
                acc["second", qual, module] += clock() - t
            cnt[qual, module] += 1

    setattr(owner, name, timed)
    # modules that imported the function by name call their own reference: patch those too
    for m in list(sys.modules.values()):
        if getattr(m, "__name__", "").startswith("htd_refine") and m is not owner and getattr(m, name, None) is f:
            setattr(m, name, timed)


class _GCClock:
    """CPU time and passes per generation of the cyclic garbage collector (``gc.callbacks``), since :meth:`reset`."""

    def __init__(self):
        import gc

        self.reset()
        gc.callbacks.append(self._cb)

    def reset(self):
        self.cpu, self.passes, self._t = 0.0, [0, 0, 0], 0.0

    def _cb(self, phase, info):
        if phase == "start":
            self._t = time.process_time()
        else:
            self.cpu += time.process_time() - self._t
            self.passes[info["generation"]] += 1

    def line(self) -> str:
        return f"gc {self.cpu:.3f} s, {'/'.join(map(str, self.passes))} passes"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--first", action="store_true", help="also print the first run's stages (lazy imports etc.)")
    ap.add_argument("--keep-freed", action="store_true",
                    help="keep freed heap memory as the command line does (core/malloc.py; off: glibc's default)")
    ap.add_argument("--freeze-gc", action="store_true",
                    help="import torch with the collector off, then freeze, as the CLI does (core/startup_gc.py)")
    ap.add_argument("--threads", type=int, default=1, help="torch's threads and the solver's halves (1 or 2)")
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", str(a.threads))
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI sets it (cli._passive_openmp)
    if a.keep_freed:
        from htd_refine.core.malloc import keep_freed_memory

        keep_freed_memory()
    import contextlib

    from htd_refine.core.startup_gc import imports_without_gc

    clock = _GCClock()
    t0 = time.process_time()
    with imports_without_gc() if a.freeze_gc else contextlib.nullcontext():
        import torch
    t_torch, gc_torch = time.process_time() - t0, clock.line()
    torch.set_num_threads(a.threads)
    t1 = time.process_time()
    import htd_refine.commands.refine  # noqa: F401  (what the CLI imports for refine)
    from htd_refine.pipeline import RefineJob, refine_file

    t_lib = time.process_time() - t1
    from long_refine import write_inputs

    from htd_refine.optim.blocktri_split import set_halves

    set_halves(a.threads)  # as pipeline.steps.apply_runtime does for --threads

    acc, cnt = collections.defaultdict(float), collections.Counter()
    # two threads: each call's own thread's CPU (process CPU would count the other thread's too)
    cpu = time.process_time if a.threads == 1 else time.thread_time
    for module, qual, _ in STAGES:
        _wrap(acc, cnt, module, qual, cpu)
    best = first = None
    with tempfile.TemporaryDirectory() as tmp:
        src, _ = write_inputs(a.frames, Path(tmp))
        for _ in range(a.repeats):
            acc.clear()
            cnt.clear()
            clock.reset()
            t, w = time.process_time(), time.perf_counter()
            refine_file(RefineJob(input=src, output=Path(tmp) / "out.npz"))
            total = time.process_time() - t
            acc["wall"] = time.perf_counter() - w
            if first is None:
                first = (total, dict(acc), dict(cnt), clock.line())
            if best is None or total < best[0]:
                best = (total, dict(acc), dict(cnt), clock.line())
    total, acc_b, cnt_b, gc_run = best
    show_first = a.first and a.repeats > 1
    print(f"refine_file, {a.frames:,} frames, default options, {a.threads} thread(s); {os.cpu_count()}-core CPU, torch "
          f"{torch.__version__}; load {os.getloadavg()[0]:.2f}")
    print(f"{'import torch':48s} {t_torch:7.3f} s CPU   ({gc_torch}{', frozen after' if a.freeze_gc else ''})")
    print(f"{'the rest of the imports (refine command)':48s} {t_lib:7.3f} s")
    first_total = f"   first run {first[0]:7.3f} s" if show_first else ""
    print(f"{'refine_file (read .. write)':48s} {total:7.3f} s" + first_total + f"   ({gc_run}; "
          f"{acc_b['wall']:.3f} s wall)")
    for module, qual, label in STAGES:
        k = (qual, module)
        if cnt_b.get(k):
            extra = f"   first run {first[1].get(k, 0.0):7.3f} s" if show_first else ""
            second = acc_b.get(("second", *k))
            second = f"; {second:.3f} s of it in the second thread" if second else ""
            print(f"{label:48s} {acc_b[k]:7.3f} s  ({cnt_b[k]} calls; {acc_b[('wall', *k)]:.3f} s wall{second}){extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
