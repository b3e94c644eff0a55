"""Before / after, per clip: the worst-case table of two sets of stress bench JSONs (issue 25).

    python benchmarks/worst_compare.py --before main_s0.json main_s1.json --after new_s0.json new_s1.json

Each JSON is one seed of ``htd-refine bench ... --json`` (same command before and after). Printed, as a
Markdown table per (init, cell): the worst clip's ratio refined / init of WA-MPJPE / RTE and (clips over
WA x1.10 / RTE x1.50) for every seed before and after (:mod:`htd_refine.bench.worst`); then per seed the
totals (clips over either limit, worse WA, worst ratios, unmarked reprojection regressions, retries, "uncertain"
marks and fallbacks, the clips over a limit unmarked / marked, pooled mean WA-MPJPE in mm), and every clip over a
limit after, with its scale and guard status.
"""
from __future__ import annotations

import argparse
import json
import sys


def _load(path):
    with open(path) as f:
        return json.load(f)


def _cells(res):
    from htd_refine.bench.worst import worst_case

    return {(r["init"], r["cell"]): r for r in worst_case(res)}


def _fmt(r) -> str:
    if r is None:
        return "–"
    w = r["worst"]
    wa, rte = w.get("wa_mpjpe", {}).get("ratio"), w.get("rte", {}).get("ratio")
    tail = "".join(f", {r[k]} {k}" for k in ("retried", "fallback") if r[k])
    return (f"{wa if wa is not None else float('nan'):.2f} / {rte if rte is not None else float('nan'):.2f} "
            f"({r['over_limit']['wa_mpjpe']}/{r['over_limit']['rte']}{tail})")


def _over(pc, m="htd_refine"):
    """(WA-MPJPE ratio, RTE ratio (0 where missing), over a limit of bench.worst.LIMITS)."""
    from htd_refine.bench.worst import clip_ratios, over_limits

    q = clip_ratios(pc, m)
    return q["wa_mpjpe"] or 0.0, q["rte"] or 0.0, over_limits(q)


def _totals(res) -> str:
    from htd_refine.bench.worst import summary

    s = summary(res)
    pcs = res["_meta"]["per_clip"]
    either = sum(_over(p)[2] for p in pcs)
    wa = [p["metrics"]["htd_refine"]["wa_mpjpe"] for p in pcs]
    return (f"over WA/RTE {s['over_limit']['wa_mpjpe']}/{s['over_limit']['rte']} (either {either}), worse WA "
            f"{s['worse']['wa_mpjpe']}, worst {s['worst']['wa_mpjpe']:.2f} / {s['worst']['rte']:.2f}, reprojection "
            f"worse unmarked {s['reproj_worse_unmarked']}, retried {s['retried']}, uncertain {s['uncertain']}, "
            f"fallback {s['fallback']}, over a limit unmarked {s['over_limit_unmarked']} / marked "
            f"{sum(s['over_limit_marked'].values())}, pooled WA {sum(wa) / len(wa):.2f} mm")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", nargs="+", required=True)
    ap.add_argument("--after", nargs="+", required=True)
    a = ap.parse_args(argv)
    if len(a.before) != len(a.after):
        print("--before and --after need one JSON per seed each, in the same order", file=sys.stderr)
        return 2
    before, after = [_load(p) for p in a.before], [_load(p) for p in a.after]
    seeds = [r["_meta"].get("seed", i) for i, r in enumerate(after)]
    cb, ca = [_cells(r) for r in before], [_cells(r) for r in after]
    keys = list(ca[0])
    head = ["init", "cell"] + [f"seed {s} {w}" for s in seeds for w in ("before", "after")]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for k in keys:
        row = [k[0], k[1]] + [_fmt(c.get(k)) for pair in zip(cb, ca) for c in pair]
        print("| " + " | ".join(row) + " |")
    for s, rb, ra in zip(seeds, before, after):
        print(f"\nseed {s}: before {_totals(rb)}\nseed {s}: after  {_totals(ra)}")
        for p in ra["_meta"]["per_clip"]:
            qw, qr, bad = _over(p)
            if bad:
                info = (p.get("refine") or {}).get("htd_refine", {})
                print(f"  over: {p['init']} {p['scene']}/{p['camera_source']} {p['clip']}: WA x{qw:.2f} RTE x{qr:.2f}, "
                      f"scale {info.get('scale', 1.0):.2f} (SLAM layout x{info.get('camera_scale_true', 1.0):.2f}), "
                      f"guard {info.get('guard')}; {str(info.get('scale_reason', ''))[:90]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
