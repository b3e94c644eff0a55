"""What the soft contact term costs (issue 21, round 8): the refine of the bench's dev cases with each contact setting,
in one process, the settings in turn per case and repeat (so a load change hits every setting alike).

Per (clip, init, scene/source) of ``htd-refine bench``'s simulation (:func:`feet_contacts_diag.dev_cases`: same
seeds, cues and inits) and setting (``feet_contact_energy.py``'s syntax: ``off``, ``on``, ``on@FIELD=VALUE``), the
refine's wall and CPU seconds (the least over ``--repeats``), and two counts that no load changes: the LM's full
iterations (Gauss–Newton systems built and factored: pass 1 + pass 2 with the ground refit) and its accepted steps.
The summary gives, per setting, the median over the cases of its refine / the first setting's (wall and CPU), the
sums, and the machine's 1-minute load before and after.

    python benchmarks/feet_cost.py [--clips 0,1,2,3,4,5] [--inits tram,gvhmr] [--keys moving/exact,static/roots]
                                   [--seed 0] [--settings off,on] [--repeats 2]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from htd_refine.optim import RefineConfig, SolverConfig, refine

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402
from feet_contacts_diag import dev_case_arguments, dev_cases  # noqa: E402


class SystemCount:
    """Counts the refinement energy's Gauss–Newton systems (:func:`~htd_refine.optim.solver_lm.gn_system`; the
    contact IK's systems are its own and not counted) while installed."""

    def __init__(self):
        from htd_refine.optim import solver_lm

        self.mod, self.orig, self.n = solver_lm, solver_lm.gn_system, 0

    def __enter__(self):
        def counted(*a, **k):
            self.n += 1
            return self.orig(*a, **k)

        self.n = 0
        self.mod.gn_system = counted
        return self

    def __exit__(self, *exc):
        self.mod.gn_system = self.orig


def one(seq, body, cues, spec: str) -> dict:
    """The refine of one case with one setting: wall / CPU s, LM systems, accepted steps (pass 1 + 2)."""
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    rc = replace(rc, energy=replace(rc.energy, contact=setting(spec)))
    with SystemCount() as sc:
        t0, c0 = time.perf_counter(), time.process_time()
        res = refine(seq, body, cues, rc)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    cr = res.solver.get("contact_refit") or {}
    steps = f"{cr['pass1_iters']}+{cr['pass2_iters']}" if cr else f"{res.iters}"
    return {"wall": wall, "cpu": cpu, "systems": sc.n, "steps": steps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/roots")
    ap.add_argument("--settings", default="off,on")
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(1)
    specs = a.settings.split(",")
    load0 = os.getloadavg()[0]
    rows = {s: [] for s in specs}
    print("case | " + " | ".join(f"{s}: wall / cpu s, systems, steps" for s in specs))
    for ci, init, key, gt, scene, seq, cues, body in dev_cases(a):
        best: dict = {}
        for _ in range(a.repeats):
            for spec in specs:
                r = one(seq, body, cues, spec)
                b = best.setdefault(spec, r)
                b["wall"], b["cpu"] = min(b["wall"], r["wall"]), min(b["cpu"], r["cpu"])
        for spec in specs:
            rows[spec].append(best[spec])
        print(f"{ci} {init} {key} | " + " | ".join(
            f"{best[s]['wall']:.2f} / {best[s]['cpu']:.2f}, {best[s]['systems']}, {best[s]['steps']}" for s in specs),
            flush=True)
    ref = rows[specs[0]]
    print(f"load {load0:.1f} -> {os.getloadavg()[0]:.1f}; {len(ref)} cases, least of {a.repeats} runs each")
    print(f"| setting | refine / {specs[0]} (median, wall) | (median, CPU) | refine s (sum, wall) | LM systems (sum) |")
    print("|---|---|---|---|---|")
    for spec in specs:
        rw = np.median([r["wall"] / b["wall"] for r, b in zip(rows[spec], ref)])
        rc = np.median([r["cpu"] / b["cpu"] for r, b in zip(rows[spec], ref)])
        print(f"| {spec} | {rw:.2f} | {rc:.2f} | {sum(r['wall'] for r in rows[spec]):.1f} | "
              f"{sum(r['systems'] for r in rows[spec])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
