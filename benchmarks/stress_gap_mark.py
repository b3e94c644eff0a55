"""Where the planted feet prefer the other run, but not clearly: a mark for the gap between the checks (issue 25).

    PYTHONPATH=src python benchmarks/stress_gap_mark.py --seed 0 --from runs/sp0.json --json runs/gm0.json
    python benchmarks/stress_gap_mark.py --rows runs/gm0.json ... [--summary]

The post-solve checks (:mod:`htd_refine.optim.scale_check`, :mod:`htd_refine.optim.scale_declined`) solve a
short moving clip twice and drop the first run only when the other's planted feet slide clearly slower
(``SKATE_MIN_GAIN``: by 25 %); the "uncertain" mark (:mod:`htd_refine.optim.guard_uncertain`) covers runs whose
feet slid within 10 % of each other. Between the two, the feet prefer the run that was *not* kept by 10–25 % and
the run is written as a plain success. For every stress task on a moving camera (travel ≥ 5 cm by the rows of
``benchmarks/stress_scale_spread.py``, ``--from``) with a scale applied or a flag of the scale's evidence, the
default refinement (the bench's own run): WA-MPJPE / RTE against the init's, the guard's status and both checks'
figures (no extra solve). ``--summary``: per (slide ratio, path disagreement) what a mark of that gap would flag
(over a limit and unmarked / false alarms). A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_cases, stress_config, stress_pools, wa_rte  # noqa: E402

#: per check: (its info key in ``guard``, the first run's slide, the other's)
CHECKS = (("scale_check", "feet_speed_scaled_mps", "feet_speed_unscaled_mps"),
          ("declined_check", "feet_speed_default_mps", "feet_speed_uncalibrated_mps"))


def gap(r) -> tuple:
    """(the kept run's slide over the other run's, path disagreement %) of the first check that solved two runs,
    or (nan, nan): a ratio above 1 means the other run's feet slide slower."""
    for key, first, other in CHECKS:
        info = r.get(key) or {}
        v1, v2, p = info.get(first), info.get(other), info.get("path_disagreement_pct")
        if v1 is None or v2 is None or p is None:
            continue
        kept, lost = (v1, v2) if info.get("kept", True) else (v2, v1)
        return (kept / lost if lost > 0 else float("nan")), p
    return float("nan"), float("nan")


def over(r) -> bool:
    from htd_refine.bench.worst import LIMITS

    return r["wa"] > LIMITS["wa_mpjpe"] * r["init_wa"] or r["rte"] > LIMITS["rte"] * r["init_rte"]


def summary(rows, ratios=(1.0, 1.05, 1.1, 1.15, 1.2), paths=(0.0, 2.0, 3.0, 5.0)) -> str:
    n_over = sum(over(r) for r in rows)
    n_um = sum(over(r) and r["status"] == "ok" for r in rows)
    out = [f"{len(rows)} tasks; {n_over} over a limit, {n_um} of them unmarked"]
    for q in ratios:
        for p in paths:
            f = [r for r in rows if r["status"] == "ok" and gap(r)[0] > q and gap(r)[1] > p]
            fo = sum(over(r) for r in f)
            out.append(f"kept run's feet slide > x{q:.2f} the other's, paths differ > {p:.0f} %: flags {len(f)} "
                       f"({fo} over a limit, unmarked before; {len(f) - fo} false alarms)")
    return "\n".join(out)


def line(r) -> str:
    q, p = gap(r)
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:12]:12s} right {r['right']:.2f} "
            f"s0 {r['s_pre']:.2f} s {r['s']:.2f} | WA x{r['wa'] / r['init_wa']:.2f} "
            f"RTE x{r['rte'] / r['init_rte']:.2f} "
            f"{'OVER ' if over(r) else ''}{r['status']} | slide kept/other {q:.2f} path {p:.1f} %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src")
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+")
    ap.add_argument("--summary", action="store_true")
    a = ap.parse_args(argv)
    if a.rows:
        rows = [r for p in a.rows for r in json.load(open(p))]
        print(summary(rows) if a.summary else "\n".join(line(r) for r in rows))
        return 0
    import torch

    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine

    torch.set_num_threads(1)
    with open(a.src) as f:
        sp = {(r["clip"], r["scene"], r["source"], r["init"]): r for r in json.load(f)}
    want = {k for k, r in sp.items() if r["camera_travel_m"] >= 0.05 and (r["s"] != 1.0 or r["flags"])}
    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    rows = []
    for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools, want):
        g = _gt_dict(gt, scene)
        iw, ir = wa_rte(body, seq, g, gt.fps)
        res = refine(seq, body, cues, cfg)
        wa, rte = wa_rte(body, res.sequence, g, gt.fps)
        gd = res.guard or {}
        num = lambda d: {k: v for k, v in (d or {}).items() if isinstance(v, (int, float, bool, str))}  # noqa: E731
        s = sp[(gt.name, kind, source, init)]
        rows.append({"seed": a.seed, "clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw,
                     "init_rte": ir, "right": s["right"], "s_pre": s["s"], "s": float(res.scale), "wa": wa, "rte": rte,
                     "status": gd.get("status", "off"), "scale_check": num(gd.get("scale_check")),
                     "declined_check": num(gd.get("declined_check")), "path_check": num(gd.get("path_check"))})
        print(line(rows[-1]), flush=True)
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
