"""The contact IK's second Gauss–Newton system, decided on the benchmark's metrics (issue 22, round 6).

    python benchmarks/ik_second_system.py --out DIR [--seeds 2,3] [--sources roots,exact,slam] [--max-clips 6]
    python benchmarks/ik_second_system.py --table DIR
    python benchmarks/ik_second_system.py --real VARIANT [feet_real.py's options]   # the real GVHMR demos

The contact IK (``optim/postproc._contact_ik_gn``) runs up to ``min(PostprocConfig.iters, 5)`` full LM
iterations (Gauss–Newton system + factorisation), each followed by chord steps, and stops when a step lowers
its energy by less than ``ftol`` (relative). Before round 6 ``ftol`` was 1e-6 (``htd_ik_ftol6``); the default
is now ``optim.postproc.IK_FTOL`` = 1e-5 (``htd_refine``), decided with this script. ``htd_ik1`` keeps the
first system only (``iters=1``; its chord steps go on while they lower the energy), ``htd_ik_chord8`` allows
8 chord steps per system. The script runs the bench's own tasks (:func:`htd_refine.bench.task.run_task`: the
dev pool, ``--max-frames 240``, the same draws as ``htd-refine bench``) with every method of :data:`VARIANTS`
(the IK's ``LMSettings`` changed for the call) on the same simulated input, and appends each task's metrics
and the methods' seconds to ``DIR/s<seed>.jsonl`` (tasks already there are skipped, so a cut run resumes).
``--table`` prints, for each method against ``htd_ik_ftol6``, per (init, scene/source) the mean of each
metric for both, the tasks worse / better beyond ``--tol`` relative and a **bold** cell where the mean is
worse by more than the seed noise (the larger |seed 2 − seed 3| of the two methods' cell means, at least
0.05, as ``feet_heldout.py``), the worst task's relative change and the wall time. ``--real METHOD`` runs
``benchmarks/feet_real.py`` (the real demos: jitter, reprojection, drift, pops, feet) with every refine's
contact IK set as the method says (its ``refined`` row is the method's).
One thread; figures depend on nothing but the draws (CPU time is printed, not asserted).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

COLUMNS = "pops,fs,pen_depth,contact_height,mpjae,wa_mpjpe,pa_mpjpe,jitter,ankle_speed_kept"
#: method -> the contact IK's LMSettings fields changed. ``htd_ik_ftol6`` is the IK before round 6 (ftol 1e-6,
#: the baseline the others are compared with); ``htd_refine`` the default (optim.postproc.IK_FTOL = 1e-5).
VARIANTS = {
    "htd_ik_ftol6": {"ftol": 1e-6},
    "htd_refine": {},
    "htd_ik1": {"max_iters": 1, "ftol": 1e-6},  # the first Gauss–Newton system only (= PostprocConfig.iters=1)
    "htd_ik_chord8": {"chord_steps": 8, "ftol": 1e-6},  # up to 8 chord steps per system instead of 4
}
BASE = "htd_ik_ftol6"
METHODS = tuple(VARIANTS)


def _patch(name: str):
    """Wrap ``solver_lm.lm_solve`` so that the contact IK runs with VARIANTS[name]; returns the original."""
    import htd_refine.optim.solver_lm as solver_lm
    from htd_refine.optim.ik_gn import IKProblem

    solve, change = solver_lm.lm_solve, VARIANTS[name]

    def variant(prob, settings=solver_lm.LMSettings(), *a, **k):
        if isinstance(prob, IKProblem):
            settings = replace(settings, **change)
        return solve(prob, settings, *a, **k)

    solver_lm.lm_solve = variant  # postproc imports lm_solve from the module when the IK runs
    return solve


def _run_variant(m, ctx):
    """run_htd with the contact IK's settings changed as VARIANTS[m.name] says (lm_solve wrapped for the call)."""
    import htd_refine.optim.solver_lm as solver_lm
    from htd_refine.bench.methods import run_htd

    solve = _patch(m.name)
    try:
        return run_htd(m, ctx)
    finally:
        solver_lm.lm_solve = solve


def _register():
    from htd_refine.bench.methods import METHOD, BenchMethod

    for name in VARIANTS:
        if name != "htd_refine" and name not in METHOD:
            METHOD[name] = BenchMethod(name, "diagnostic", _run_variant)


def run(a) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_tasks
    from htd_refine.bench.task import run_task
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools

    torch.set_num_threads(1)
    _register()
    os.makedirs(a.out, exist_ok=True)
    test, train = dev_pools(None, a.max_clips, 6, 240)
    body = SkeletonBody(family=test[0].family)
    for seed in (int(s) for s in a.seeds.split(",")):
        path = os.path.join(a.out, f"s{seed}.jsonl")
        done = set()
        if os.path.exists(path):
            with open(path) as f:
                done = {json.loads(line)["name"] for line in f if line.strip()}
        cfg = BenchConfig(scenes=("static", "moving"), camera_sources=tuple(a.sources.split(",")),
                          inits=("tram", "gvhmr"), methods=METHODS, ablation_inits=None, ablation_scenes=None,
                          seed=seed, solver="lm", max_frames=240, progress=False)
        ranges = cue_ranges(train, cfg)
        for t in make_tasks(test, cfg, {}, ranges, body, False):
            name = f"s{seed}_{t.clip}_{t.scene}_{t.source}_{t.init}"
            if name in done:
                continue
            c0 = time.process_time()
            with torch.no_grad():
                r = run_task(t)
            rec = {"name": name, "seed": seed, "clip": t.gt.name, "scene": t.scene, "camera_source": t.source,
                   "init": t.init, "metrics": r.metrics, "seconds": r.seconds, "cpu_s": time.process_time() - c0,
                   "load": os.getloadavg()[0]}
            with open(path, "a") as f:
                f.write(json.dumps(rec) + "\n")
            print(f"{name}: " + " / ".join(f"{r.seconds[m]:.1f}" for m in METHODS) + " s", flush=True)
    return 0


def _bad(c: str, v: np.ndarray) -> np.ndarray:
    return np.abs(100 - v) if c.endswith("_kept") else v


def table(a) -> int:
    recs = []
    for name in sorted(os.listdir(a.table)):
        if name.endswith(".jsonl"):
            with open(os.path.join(a.table, name)) as f:
                recs += [json.loads(line) for line in f if line.strip()]
    cols = a.columns.split(",")
    print(f"{len(recs)} tasks ({platform.machine()}, {os.cpu_count()} cores, one thread; load median "
          f"{np.median([r['load'] for r in recs]):.1f}). Per (init, scene/source): mean of the cell's tasks, "
          f"before → variant (worse/better tasks beyond {a.tol} relative; ankle_speed_kept as |100 − x|); "
          "**bold**: the mean worse by more than the seed noise (the larger |seed 2 − seed 3| of the two rows' "
          "cell means, at least 0.05)")
    for var in METHODS[1:]:
        print(f"\n### {BASE} (ftol 1e-6, before) → {var}: contact IK settings {VARIANTS[var] or 'default'}")
        print(_variant_table(recs, var, cols, a.tol))
    return 0


def _variant_table(recs, var, cols, tol) -> str:
    cells = defaultdict(list)
    for r in recs:
        cells[(r["init"], f"{r['scene']}/{r['camera_source']}")].append(r)
    lines = ["| init | scene/source | tasks | " + " | ".join(cols) + " | worse |",
             "|---|---|---|" + "---|" * (len(cols) + 1)]
    for (init, key), rows in sorted(cells.items(), key=lambda kv: (kv[0][0] != "tram", kv[0][1])):
        seed = np.array([r["seed"] for r in rows])
        out, worse_cols = [], []
        for c in cols:
            bv = _bad(c, np.array([r["metrics"][BASE][c] for r in rows], float))
            av = _bad(c, np.array([r["metrics"][var][c] for r in rows], float))
            worse = int(np.sum(av > bv * (1 + tol) + 1e-9))
            better = int(np.sum(av < bv * (1 - tol) - 1e-9))
            cell = f"{np.nanmean(bv):.3f} → {np.nanmean(av):.3f} ({worse}/{better})"
            seeds = sorted(set(seed.tolist()))
            if len(seeds) >= 2:
                s0, s1 = seeds[:2]
                noise = max(abs(np.nanmean(bv[seed == s0]) - np.nanmean(bv[seed == s1])),
                            abs(np.nanmean(av[seed == s0]) - np.nanmean(av[seed == s1])), 0.05)
                if float(np.nanmean(av) - np.nanmean(bv)) > noise:
                    cell = f"**{cell}**"
                    worse_cols.append(c)
            out.append(cell)
        lines.append(f"| {init} | {key} | {len(rows)} | " + " | ".join(out) + f" | {', '.join(worse_cols) or 'none'} |")
    rel = {c: [] for c in cols}
    for r in recs:
        for c in cols:
            b = float(_bad(c, np.array(r["metrics"][BASE][c])))
            n = float(_bad(c, np.array(r["metrics"][var][c])))
            rel[c].append((n - b) / max(abs(b), 1e-9))
    lines.append(f"worst task, (variant − {BASE}) / {BASE}: "
                 + ", ".join(f"{c} {100 * max(v):+.3f} %" for c, v in rel.items() if v))
    s = np.array([[r["seconds"][BASE], r["seconds"][var]] for r in recs])
    lines.append(f"refine + scoring wall per task, median: {BASE} {np.median(s[:, 0]):.2f} s, {var} "
                 f"{np.median(s[:, 1]):.2f} s")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out")
    ap.add_argument("--table")
    ap.add_argument("--seeds", default="2,3")
    ap.add_argument("--sources", default="roots,exact,slam")
    ap.add_argument("--max-clips", type=int, default=6)
    ap.add_argument("--columns", default=COLUMNS)
    ap.add_argument("--tol", type=float, default=0.02)
    ap.add_argument("--real", choices=METHODS, help="run feet_real.py with this variant's contact IK")
    a, rest = ap.parse_known_args()
    if a.real:
        import torch

        torch.set_num_threads(1)
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import feet_real

        _patch(a.real)
        print(f"contact IK: {a.real} {VARIANTS[a.real]}")
        sys.argv = ["feet_real.py", *rest]
        return feet_real.main()
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    if a.table:
        return table(a)
    if not a.out:
        ap.error("--out or --table")
    return run(a)


if __name__ == "__main__":
    sys.exit(main())
