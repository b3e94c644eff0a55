"""Where a declined scale forced the robust start, do the planted feet prefer the uncalibrated run? (issue 25)

    PYTHONPATH=src python benchmarks/stress_declined_solve.py --seed 0 [--static] [--json dc0.json]
    python benchmarks/stress_declined_solve.py --rows dc0.json dc1.json ... --sweep 0,0.1,0.2,0.25,0.3
    python benchmarks/stress_declined_solve.py --rows dc0.json --bench main_s0.json --gain 0.2 --out composed_s0.json

For every stress task (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``;
:func:`scale_candidates.stress_cases`) whose pre-processing declined the scale in a way that changes the robust
start (:func:`htd_refine.optim.scale_declined.declined_start`: image motion called the layout metric, or the two
image cues pointed opposite ways) on a moving camera (``--static``: static ones too, for contrast): the
refinement with the default configuration but without the declined check (``declined_check=False``: the run
main makes) and with the scale calibration off. Of each: WA-MPJPE / RTE (mm, %) and the planted feet's robust
world speed (``skate``, m/s: what :mod:`htd_refine.optim.scale_declined` compares). ``--sweep``: per threshold,
the runs the check would switch (better / worse by WA-MPJPE) and the clips over a limit among these tasks
before -> after. A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, presolve, stress_cases, stress_config, stress_pools, wa_rte  # noqa: E402
from stress_skate_compose import STATIC_CAMERA_M, compose_files, compose_runs, load_rows, sweep_switch  # noqa: E402
from stress_skate_solve import camera_travel  # noqa: E402


def _solve(refine, seq, body, cues, cfg, g, fps) -> dict:
    from htd_refine.optim.scale_skate import sequence_feet_speed

    res = refine(seq, body, cues, cfg)
    wa, rte = wa_rte(body, res.sequence, g, fps)
    fig = ((res.guard or {}).get("attempts") or [{}])[-1].get("figures", {})
    return {"s": float(res.scale), "wa": wa, "rte": rte, "skate": sequence_feet_speed(body, res.sequence),
            "reproj": fig.get("reprojection_px_mean"), "start": bool(res.start.get("applied")),
            "status": (res.guard or {}).get("status", "ok")}


def sweep(rows: list, gains) -> str:
    """Per threshold and camera kind: tasks, switched (better / worse by WA-MPJPE), clips over a limit before ->
    after."""
    return sweep_switch(rows, gains, "default", "uncal")


def switches(r, gain: float, min_drop: float = 0.0) -> bool:
    """Whether the check keeps the uncalibrated run of one row: a moving camera, its feet slower than (1 − gain) ×
    the default's and, with ``min_drop`` (m/s), slower by at least that much."""
    x, y = r["default"]["skate"], r["uncal"]["skate"]
    return r["camera_travel_m"] >= STATIC_CAMERA_M and y < (1.0 - gain) * x and x - y >= min_drop


def compose(bench: dict, rows: list, gain: float, min_drop: float = 0.0) -> tuple[dict, list]:
    """(a stress bench JSON made without the check, with the uncalibrated run's WA-MPJPE and RTE where the check
    keeps it; the rows it switched): the bench with the check, from runs already made (the default run is the
    bench's own task, the uncalibrated one what the check solves)."""
    return compose_runs(bench, rows, lambda r: switches(r, gain, min_drop), "uncal",
                        "uncalibrated: the planted feet slide less without the declined scale's start (composed)")


def line(r) -> str:
    x, y = r["default"], r["uncal"]
    iw, ir = r["init_wa"], r["init_rte"]
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:14]:14s} right {r['right']:.2f} "
            f"{r['flag']:8s} | WA x{x['wa'] / iw:.2f} vs x{y['wa'] / iw:.2f} RTE x{x['rte'] / ir:.2f} vs "
            f"x{y['rte'] / ir:.2f} | skate {x['skate']:.3f} vs {y['skate']:.3f} ({y['skate'] / x['skate']:.2f}) | "
            f"reproj {x['reproj']:.1f} vs {y['reproj']:.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--static", action="store_true", help="static cameras too (contrast)")
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+", help="JSONs of earlier runs: print them (and --sweep) and stop")
    ap.add_argument("--sweep", help="comma-separated gains")
    ap.add_argument("--bench", help="with one --rows JSON, --gain and --out: the bench JSON of the same seed composed "
                    "with the check (compose)")
    ap.add_argument("--gain", type=float)
    ap.add_argument("--min-drop", type=float, default=0.0, help="m/s: the slide must also fall by this much")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    if a.bench:
        return compose_files(a.bench, a.rows[0], a.out, compose, a.gain, a.min_drop, line=line)
    if a.rows:
        rows = load_rows(a.rows)
        print("\n".join(line(r) for r in rows))
        if a.sweep:
            print(sweep(rows, [float(g) for g in a.sweep.split(",")]))
        return 0
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine
    from htd_refine.optim.scale_declined import declined_start

    pools = stress_pools()
    if pools is None:
        return 2
    c = stress_config()
    base = replace(c, scale=replace(c.scale, declined_check=False))
    off = replace(base, scale=replace(base.scale, calibration=False))
    rows = []
    for _, gt, kind, _scene, source, init, seq, cues, body in stress_cases(a.seed, pools):
        travel = camera_travel(seq)
        if travel < STATIC_CAMERA_M and not a.static:
            continue
        st = presolve(seq, body, cues, base)
        if not declined_start(float(st.scale_res.scale), st.scale_res.as_dict()):
            continue
        ev = st.scale_res.evidence
        g = _gt_dict(gt, _scene)
        iw, ir = wa_rte(body, seq, g, gt.fps)
        r = {"seed": a.seed, "clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw,
             "init_rte": ir, "right": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "camera_travel_m": travel,
             "flag": "metric" if ev.get("motion_metric") else "opposite",
             "k": ev.get("keypoint_size_scale"), "sigma": (ev.get("motion_fit") or {}).get("sigma"),
             "default": _solve(refine, seq, body, cues, base, g, gt.fps),
             "uncal": _solve(refine, seq, body, cues, off, g, gt.fps)}
        rows.append(r)
        print(line(r), flush=True)
    print(f"{len(rows)} tasks")
    if a.sweep:
        print(sweep(rows, [float(g) for g in a.sweep.split(",")]))
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
