"""The pops inside our lock (issue 21, round 9): how fast the solve's foot, the lock's target and the output move
there, and the lock weight w.

A pop: a foot point (toe/heel) faster than 0.2 m/s on a frame where the GT's is slower than 0.1 m/s. For the pops
where the post-processing's lock weight w ≥ 0.5 (``feet_pops_lock.py``'s weight: the larger of the lateral and depth
locks'), prints per dev case the median speed of the solve's foot (before the post-processing), of the lock target,
of the output and of the GT, each one's share above 0.2 m/s, and w's 10 / 50 / 90th percentiles. Default options.

    PYTHONPATH=src python benchmarks/feet_pops_inlock.py [--clips 0] [--inits tram,gvhmr] [--keys static/roots]
                                                         [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contacts_diag import dev_case_arguments, dev_cases, speeds  # noqa: E402
from feet_pops_lock import refine_capturing_lock  # noqa: E402

from htd_refine.bench.methods import fk  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig  # noqa: E402


def refine_lock_targets(seq, body, cues) -> tuple:
    """(refined sequence, lock weight (T,4), lock targets (T,4,3), the solve's foot points (T,4,3)), default
    options."""
    out, got = refine_capturing_lock(seq, body, cues, RefineConfig(solver=SolverConfig(method="lm"), progress=False))
    return out, got["w"], got["tg"], got["solve"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "static/roots")
    ap.set_defaults(clips="0")
    a = ap.parse_args()
    torch.set_num_threads(1)
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        out, w, tg, solve = refine_lock_targets(seq, body, cues)
        fps = gt.fps
        v = {"solve": speeds(solve, fps), "target": speeds(tg, fps), "output": speeds(fk(body, out)[1], fps),
             "gt": speeds(gt.feet, fps)}
        pop = (v["output"] > 0.2) & (v["gt"] < 0.1)
        held = pop & (w >= 0.5)
        print(f"{ci} {init} {key}: {int(pop.sum())} pop foot-frames, {int(held.sum())} with w >= 0.5")
        if held.any():
            for name, s in v.items():
                print(f"  {name:7s} median {np.median(s[held]):.3f} m/s, share > 0.2: {np.mean(s[held] > 0.2):.2f}")
            print("  w 10/50/90 %:", np.round(np.percentile(w[held], [10, 50, 90]), 2).tolist())
    return 0


if __name__ == "__main__":
    sys.exit(main())
