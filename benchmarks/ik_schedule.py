"""The contact IK's iteration schedule: what fewer Gauss–Newton systems would save, and what they would move.

    PYTHONPATH=src python benchmarks/ik_schedule.py                    # the long_refine.py walk, 1,000 frames
    PYTHONPATH=src python benchmarks/ik_schedule.py --input IN.npz     # any input refine reads

The contact IK (``optim/postproc._contact_ik_gn``) is the same LM as the refinement: on the 1,000-frame walk
it takes a full iteration (Gauss–Newton system + factorisation) and four chord steps (the same factorisation,
fresh gradients); with ``ftol`` 1e-6 (before issue 22 round 6) it built a second system for a 4e-5 relative
decrease (42 % of the IK's CPU). The default is now ``optim.postproc.IK_FTOL`` = 1e-5, decided on the bench's
metrics and the real demos (``benchmarks/ik_second_system.py``). This script refines the input once with
default options (one thread), keeps the IK problem the refine solved, solves it again with the default
settings and with variants, and prints each one's CPU time (``time.process_time``), iterations, stop reason,
final energy and the largest / mean change of the body's joints (mm) against the default solution. Nothing
is timed in the tests; CPU time, not wall: on a shared machine it is the figure that grows least with other
jobs.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

#: (label, LMSettings fields changed)
VARIANTS = [
    ("default (as refine runs it)", {}),
    ("8 chord steps (one full iteration)", {"chord_steps": 8}),
    ("ftol 1e-6 (the IK before round 6)", {"ftol": 1e-6}),
    ("one full iteration, 8 chord steps, ftol 1e-7", {"max_iters": 1, "chord_steps": 8, "ftol": 1e-7}),
]


def _capture(src: Path, out: Path):
    """Refine ``src`` with default options; the contact IK's (problem, settings) as the refine solved it."""
    import htd_refine.optim.solver_lm as solver_lm
    from htd_refine.optim.ik_gn import IKProblem
    from htd_refine.pipeline import RefineJob, refine_file

    seen = {}
    solve = solver_lm.lm_solve

    def spy(prob, settings=solver_lm.LMSettings(), *a, **k):
        if isinstance(prob, IKProblem):
            seen["prob"], seen["settings"] = prob, settings
        return solve(prob, settings, *a, **k)

    solver_lm.lm_solve = spy  # postproc imports lm_solve from the module when the IK runs
    try:
        refine_file(RefineJob(input=src, output=out))
    finally:
        solver_lm.lm_solve = solve
    if "prob" not in seen:
        raise SystemExit(f"{src}: refine ran no contact IK (no contact found), nothing to compare")
    return seen["prob"], seen["settings"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--input", type=Path, help="an input refine reads (default: the long_refine.py walk)")
    ap.add_argument("--frames", type=int, default=1000, help="frames of the walk (without --input)")
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from htd_refine.optim.lm_memo import EnergyMemo
    from htd_refine.optim.solver_lm import lm_solve

    with tempfile.TemporaryDirectory() as tmp:
        src = a.input
        if src is None:
            from long_refine import write_inputs

            src, _ = write_inputs(a.frames, Path(tmp))
        prob, settings = _capture(src, Path(tmp) / "out.npz")

    def joints(x):
        with torch.no_grad():
            D = prob.D
            o = prob.body(x[:, D:D + 3], x[:, :D], x[:, D + 3:D + 6], prob.betas)
            return o.joints

    ref = None
    print(f"contact IK of {src if a.input else f'the {a.frames:,}-frame walk'} ({prob.T:,} frames), one thread; "
          f"{os.cpu_count()}-core CPU, torch {torch.__version__}")
    for label, change in VARIANTS:
        s = dataclasses.replace(settings, **change)
        t = time.process_time()
        x, info = lm_solve(prob, s, memo=EnergyMemo(prob))
        cpu = time.process_time() - t
        J = joints(x)
        if ref is None:
            ref = J
        d = (J - ref).norm(dim=-1) * 1e3
        print(f"{label:46s} {cpu:6.3f} s CPU  {info['iters']} steps ({info['full_iters']} full), stop {info['stop']:9s}"
              f" E {info['energy_final']:.10g}  joints vs default: max {float(d.max()):.4f} mm, "
              f"mean {float(d.mean()):.6f} mm; load {os.getloadavg()[0]:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
