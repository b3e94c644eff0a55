"""What does declining a short clip's scale within its own per-frame spread do to the solve? (issue 25, 11th pass)

    PYTHONPATH=src python benchmarks/stress_spread_solve.py --seed 0 --from runs/sp0.json --z 8 --json runs/ss0.json
    python benchmarks/stress_spread_solve.py --rows runs/ss0.json ... [--z 5]

For every stress task of one seed (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``)
whose applied keypoint-size scale lies within ``--z`` standard errors of 1 by the rows of
``benchmarks/stress_scale_spread.py`` (``--from``), two refinements: the default (the bench's own run) and the
benchmark-only trial :class:`htd_refine.optim.scale_trials.ScaleTrials` ``(spread_z=Z)`` that declines it. Of each:
WA-MPJPE (mm), RTE (%), the applied scale, the guard's status; the task's init, the right scale and the
standard-error multiple ``z``. ``--rows``: per threshold at or below ``--z``, the tasks declined, those that go
from over a never-worse limit to within (and back), the false alarms of a mark (flagged, within the limits by
default) and the change of the sum of WA-MPJPE. A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_cases, stress_config, stress_pools, wa_rte  # noqa: E402


def z_of(r) -> float:
    """|log s| / the standard error of a spread row (inf where none)."""
    se = r.get("r_se_log")
    return abs(float(np.log(r["s"]))) / se if se else float("inf")


def over(ratio_wa: float, ratio_rte: float) -> bool:
    from htd_refine.bench.worst import LIMITS

    return ratio_wa > LIMITS["wa_mpjpe"] or ratio_rte > LIMITS["rte"]


def summary(rows, zs=(3.0, 5.0, 8.0)) -> str:
    out = []
    for z in zs:
        sel = [r for r in rows if r["z"] < z]
        o0 = [r for r in sel if over(r["default"]["wa"] / r["init_wa"], r["default"]["rte"] / r["init_rte"])]
        o1 = [r for r in sel if over(r["trial"]["wa"] / r["init_wa"], r["trial"]["rte"] / r["init_rte"])]
        um = [r for r in o0 if r["default"]["status"] == "ok"]
        right = sum(abs(np.log(r["s"] / r["right"])) > abs(np.log(r["right"])) for r in sel)
        dwa = sum(r["trial"]["wa"] - r["default"]["wa"] for r in sel)
        out.append(f"z < {z:g}: {len(sel)} declined ({right} farther from the right scale than 1); over a limit "
                   f"{len(o0)} -> {len(o1)} (added {len([r for r in o1 if r not in o0])}); unmarked over {len(um)}; as "
                   f"a mark: {len(sel) - len(o0)} false alarms; sum of WA-MPJPE {dwa:+.1f} mm; worst WA ratio "
                   f"{max((r['default']['wa'] / r['init_wa'] for r in sel), default=0):.2f} -> "
                   f"{max((r['trial']['wa'] / r['init_wa'] for r in sel), default=0):.2f}")
    return "\n".join(out)


def line(r) -> str:
    d, t = r["default"], r["trial"]
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:12]:12s} right {r['right']:.2f} "
            f"s {r['s']:.2f} z {r['z']:.1f} | default WA x{d['wa'] / r['init_wa']:.2f} "
            f"RTE x{d['rte'] / r['init_rte']:.2f} {d['status']} | declined s {t['s']:.2f} "
            f"WA x{t['wa'] / r['init_wa']:.2f} RTE x{t['rte'] / r['init_rte']:.2f} {t['status']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", help="stress_scale_spread.py rows of the same seed")
    ap.add_argument("--z", type=float, default=8.0)
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+")
    a = ap.parse_args(argv)
    if a.rows:
        rows = [r for p in a.rows for r in json.load(open(p))]
        print("\n".join(line(r) for r in rows))
        print(summary(rows, tuple(z for z in (3.0, 4.0, 5.0, 6.0, 8.0) if z <= a.z)))
        return 0
    import torch

    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine
    from htd_refine.optim.scale_trials import with_trials

    torch.set_num_threads(1)
    with open(a.src) as f:
        sp = {(r["clip"], r["scene"], r["source"], r["init"]): r for r in json.load(f)}
    want = {k for k, r in sp.items() if r["s"] != 1.0 and r["method"].startswith("keypoint size") and z_of(r) < a.z}
    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    trial = replace(cfg, scale=with_trials(cfg.scale, spread_z=a.z))
    rows = []
    for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools, want):
        g = _gt_dict(gt, scene)
        iw, ir = wa_rte(body, seq, g, gt.fps)
        s = sp[(gt.name, kind, source, init)]
        r = {"seed": a.seed, "clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw,
             "init_rte": ir, "right": s["right"], "s": s["s"], "z": z_of(s)}
        for name, c in (("default", cfg), ("trial", trial)):
            res = refine(seq, body, cues, c)
            wa, rte = wa_rte(body, res.sequence, g, gt.fps)
            r[name] = {"wa": wa, "rte": rte, "s": float(res.scale), "status": (res.guard or {}).get("status", "off")}
        rows.append(r)
        print(line(r), flush=True)
    print(summary(rows, tuple(z for z in (3.0, 4.0, 5.0, 6.0, 8.0) if z <= a.z)))
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
