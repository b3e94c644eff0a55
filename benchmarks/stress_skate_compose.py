"""The stress bench with the planted-feet scale check, composed from runs already made (issue 25, seventh pass).

    python benchmarks/stress_skate_compose.py --bench main_s0.json --skate sk0.json --gain 0.25 --out composed_s0.json
    python benchmarks/stress_skate_compose.py --skate sk0.json sk1.json ... --sweep 0,0.1,0.15,0.25,0.3

``--bench``: a stress bench JSON made without the check (``htd-refine bench ... --max-frames 45 --offsets 0.3,1.5
--slam-scales 0.5,2 --json``); ``--skate``: :mod:`stress_skate_solve`'s JSON of the same seed (each task with a
scale applied, solved with it and without it, with the planted feet's world speed of both). The check of
:mod:`htd_refine.optim.scale_check` (a short clip on a moving camera keeps the unscaled result where its planted
feet slide slower than (1 − gain) × the scaled result's) picks one run per task; the written JSON is the bench JSON
with the picked run's WA-MPJPE and RTE (and scale 1) where the check drops the scale, for
:mod:`worst_compare`. It equals a bench run with the check when the runs are deterministic (the scaled run is
the bench's own task, the unscaled one what the check solves); ``benchmarks/worst_compare.py`` against a real
run of the same seed shows it.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys

from htd_refine.optim.scale_guard import STATIC_CAMERA_M


def dropped(row, gain: float) -> bool:
    """Whether the check drops the scale of one :mod:`stress_skate_solve` row (every stress clip is under 4 s)."""
    x, y = row["scaled"], row["unscaled"]
    moving = row.get("camera_travel_m", 0.0) >= STATIC_CAMERA_M
    return bool(x["s"] != 1.0 and moving and y["skate"] < (1.0 - gain) * x["skate"])


def over(r, run) -> bool:
    """Whether one run of a task (a row's key, or the run's dict itself) is over a never-worse limit against the
    task's init."""
    from htd_refine.bench.worst import LIMITS

    run = r[run] if isinstance(run, str) else run
    return run["wa"] > LIMITS["wa_mpjpe"] * r["init_wa"] or run["rte"] > LIMITS["rte"] * r["init_rte"]


def load_rows(paths) -> list:
    """The per-task rows of the stress scripts' ``--json`` files, concatenated in order."""
    rows = []
    for path in paths:
        with open(path) as f:
            rows += json.load(f)
    return rows


def compose_files(bench_path, rows_path, out_path, compose, *args, line=None) -> int:
    """``--bench``: the bench JSON at ``bench_path`` composed with one run file's rows by ``compose(bench, rows,
    *args)`` (which returns the composed bench and the switched rows), written to ``out_path``; each switched row
    printed by ``line`` (none without), then how many switched. Returns 0 (an exit code)."""
    with open(bench_path) as f, open(rows_path) as g:
        out, switched = compose(json.load(f), json.load(g), *args)
    if line is not None:
        print("\n".join(line(r) for r in switched) + f"\n{len(switched)} switched")
    with open(out_path, "w") as f:
        json.dump(out, f)
    return 0


def compose_runs(bench: dict, rows: list, picks, run: str, reason: str, **info) -> tuple[dict, list]:
    """(a bench JSON with ``run``'s WA-MPJPE and RTE, its ``reason`` and ``info`` wherever ``picks(row)`` says, the
    rows it switched): a check's bench composed from runs already made (also :mod:`stress_declined_solve`)."""
    out = copy.deepcopy(bench)
    by_task = {(r["clip"], r["scene"], r["source"], r["init"]): r for r in rows}
    switched = []
    for pc in out["_meta"]["per_clip"]:
        r = by_task.get((pc["clip"], pc["scene"], pc["camera_source"], pc["init"]))
        if r is None or not picks(r):
            continue
        m = pc["metrics"]["htd_refine"]
        m["wa_mpjpe"], m["rte"] = r[run]["wa"], r[run]["rte"]
        pc.setdefault("refine", {}).setdefault("htd_refine", {}).update(info, scale_reason=reason)
        switched.append(r)
    return out, switched


def compose(bench: dict, rows: list, gain: float) -> tuple[dict, list]:
    """(bench JSON with the check applied, the rows it switched)."""
    return compose_runs(bench, rows, lambda r: dropped(r, gain), "unscaled",
                        "dropped: the planted feet slide less without it (composed)", scale=1.0)


def sweep_switch(rows: list, gains, before: str, after: str, keep=lambda r: True, what: str = "tasks") -> str:
    """Per threshold: the runs a slide check switches from ``before`` to ``after`` (moving cameras) and, for
    contrast, what the same rule would do about static cameras, among the rows ``keep`` takes; better / worse by
    WA-MPJPE, and the clips over a limit among the tasks before -> after."""
    lines = []
    for g in gains:
        for cams, moving in (("moving", True), ("static", False)):
            sel = [r for r in rows if keep(r) and (r.get("camera_travel_m", 0.0) >= STATIC_CAMERA_M) == moving]
            if not sel:
                continue
            sw = [r for r in sel if r[after]["skate"] < (1.0 - g) * r[before]["skate"]]
            better = sum(r[after]["wa"] < r[before]["wa"] for r in sw)
            o0 = sum(over(r, before) for r in sel)
            o1 = o0 - sum(over(r, before) for r in sw) + sum(over(r, after) for r in sw)
            lines.append(f"gain {g:.2f} {cams}: {len(sel)} {what}, {len(sw)} switched ({better} better, "
                         f"{len(sw) - better} worse), over a limit {o0} -> {o1}")
    return "\n".join(lines)


def sweep(rows: list, gains) -> str:
    """:func:`sweep_switch` of the scale check: the tasks with a scale, scaled -> unscaled."""
    return sweep_switch(rows, gains, "scaled", "unscaled", lambda r: r["scaled"]["s"] != 1.0, "tasks with a scale")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench")
    ap.add_argument("--skate", nargs="+", required=True)
    ap.add_argument("--gain", type=float)
    ap.add_argument("--out")
    ap.add_argument("--sweep", help="comma-separated gains: print what each does over all --skate JSONs, and stop")
    a = ap.parse_args(argv)
    if a.sweep:
        rows = load_rows(a.skate)
        print(sweep(rows, [float(g) for g in a.sweep.split(",")]))
        return 0
    if not (a.bench and a.out and a.gain is not None) or len(a.skate) != 1:
        ap.error("--bench, one --skate, --gain and --out are needed (or --sweep)")
    with open(a.bench) as f:
        bench = json.load(f)
    with open(a.skate[0]) as f:
        rows = json.load(f)
    out, switched = compose(bench, rows, a.gain)
    for r in switched:
        x, y = r["scaled"], r["unscaled"]
        print(f"dropped: {r['init']} {r['scene']}/{r['source']} {r['clip']} right {r['right']:.2f} s {x['s']:.2f}: "
              f"feet {x['skate']:.3f} -> {y['skate']:.3f} m/s, WA x{x['wa'] / r['init_wa']:.2f} -> "
              f"x{y['wa'] / r['init_wa']:.2f}, RTE x{x['rte'] / r['init_rte']:.2f} -> x{y['rte'] / r['init_rte']:.2f}")
    with open(a.out, "w") as f:
        json.dump(out, f)
    print(f"{len(switched)} scales dropped of {sum(r['scaled']['s'] != 1.0 for r in rows)} applied")
    return 0


if __name__ == "__main__":
    sys.exit(main())
