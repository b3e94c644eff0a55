"""Pool `htd-refine bench --json` runs of several seeds: the issue-#10 checks, mean ± half-range
tables, and (with --before) what changed against an earlier set of runs.

    python benchmarks/bench_seeds.py s0.json s1.json [--before old_s0.json old_s1.json] [--markdown OUT]

Checks (HTD-Refine row of every (init, scene/source) cell, on the seed mean): FS ≤ the init's,
WA-MPJPE ≤ the init's, MPJAE below the init's and every filter's, Jitter below the trajectory
filter's or within 15 % of the ground truth's. "Seed noise" of a metric in a cell = the largest
|seed a − seed b| over the compared rows; a change counts as worse only beyond it.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from htd_refine.bench.tables import INIT_TITLES, METHOD_TITLES, key_title, ordered_keys

METRICS = ("jitter", "fs", "mpjve", "mpjae", "wa_mpjpe", "w_mpjpe", "rte", "pa_mpjpe")
HEAD = ("Jitter (10 m/s^3)", "FS (mm)", "MPJVE (m/s)", "MPJAE (m/s^2)", "WA-MPJPE (mm)", "W-MPJPE (mm)", "RTE (%)",
        "PA-MPJPE (mm)")
FILTERS = ("traj_filter", "savgol", "one_euro")
#: metrics where a change is judged (lower is better)
JUDGED = ("fs", "wa_mpjpe", "jitter", "mpjae")


def load(paths):
    runs = []
    for p in paths:
        try:
            with open(p) as f:
                runs.append(json.load(f))
        except (OSError, ValueError) as e:
            print(f"{p}: not a bench --json output ({e})", file=sys.stderr)
            raise SystemExit(2)
    return runs


def cells(runs):
    """{(init, key): {method: {metric: [value per seed]}}} over the cells every run has."""
    out = {}
    for init in [k for k in runs[0] if k != "_meta"]:
        for key in ordered_keys(runs[0], [init]):
            if not all(key in r.get(init, {}) for r in runs):
                continue
            methods = [m for m in runs[0][init][key] if all(m in r[init][key] for r in runs)]
            out[(init, key)] = {m: {k: [r[init][key][m][k] for r in runs] for k in METRICS} for m in methods}
    return out


def gt_jitter(runs) -> float:
    return float(np.mean([r["_meta"]["gt_jitter"] for r in runs]))


def checks(c, gt):
    rows = []
    for (init, key), ms in c.items():
        if "htd_refine" not in ms or "init" not in ms:
            continue
        mean = {m: {k: float(np.mean(v)) for k, v in d.items()} for m, d in ms.items()}
        h, i = mean["htd_refine"], mean["init"]
        others = [m for m in ms if m in ("init",) + FILTERS]
        best_other = min(mean[m]["mpjae"] for m in others)
        jit_ok = ("traj_filter" in mean and h["jitter"] < mean["traj_filter"]["jitter"]) or abs(
            h["jitter"] - gt
        ) <= 0.15 * gt
        tf = f"traj filter {mean['traj_filter']['jitter']:.1f}; " if "traj_filter" in mean else ""
        yes = lambda ok: "yes" if ok else "NO"  # noqa: E731
        rows.append((init, key, [
            f"{yes(h['fs'] <= i['fs'])} ({h['fs']:.1f} vs {i['fs']:.1f})",
            f"{yes(h['wa_mpjpe'] <= i['wa_mpjpe'])} ({h['wa_mpjpe']:.1f} vs {i['wa_mpjpe']:.1f})",
            f"{yes(h['mpjae'] < best_other)} ({h['mpjae']:.1f} vs best other {best_other:.1f})",
            f"{yes(jit_ok)} ({h['jitter']:.1f}; {tf}GT {gt:.1f})"]))
    return rows


def fmt(vals, key) -> str:
    m, r = float(np.mean(vals)), (max(vals) - min(vals)) / 2
    d = 2 if key in ("mpjve", "rte") else 1
    return f"{m:.{d}f}" if len(vals) == 1 else f"{m:.{d}f} ±{r:.{d}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--before", nargs="+", help="earlier runs (same seeds) to compare the HTD-Refine rows against")
    ap.add_argument("--markdown", help="also write the output here")
    args = ap.parse_args()
    runs = load(args.runs)
    c = cells(runs)
    gt = gt_jitter(runs)
    out = [
        f"seeds {[r['_meta']['seed'] for r in runs]}, GT jitter {gt:.1f}",
        "",
        "| init | scene/source | FS ≤ init | WA-MPJPE ≤ init | MPJAE < init and every filter | Jitter < traj filter or "
        "within 15 % of GT |",
        "|---|---|---|---|---|---|",
    ]
    rows = checks(c, gt)
    out += [f"| {init} | {key} | " + " | ".join(r) + " |" for init, key, r in rows]
    fails = sum(any(x.startswith("NO") for x in r) for _, _, r in rows)
    out += ["", f"{len(rows) - fails} of {len(rows)} cells pass.", ""]
    if args.before:
        old = cells(load(args.before))
        out += [
            "HTD-Refine before → after (seed mean; worse = beyond seed noise, the larger |s_a − s_b| of the two rows):",
            "",
            "| init | scene/source | " + " | ".join(f"{k} before → after" for k in JUDGED) + " | worse |",
            "|---|---|" + "---|" * (len(JUDGED) + 1),
        ]
        for (init, key), ms in c.items():
            if (init, key) not in old or "htd_refine" not in ms or "htd_refine" not in old[(init, key)]:
                continue
            a, b = old[(init, key)]["htd_refine"], ms["htd_refine"]
            worse, parts = [], []
            for k in JUDGED:
                noise = max(max(a[k]) - min(a[k]), max(b[k]) - min(b[k]))
                ma, mb = float(np.mean(a[k])), float(np.mean(b[k]))
                parts.append(f"{ma:.1f} → {mb:.1f}")
                if mb - ma > noise:
                    worse.append(k)
            out.append(f"| {init} | {key} | " + " | ".join(parts) + f" | {', '.join(worse) or 'none'} |")
        out.append("")
    keys = list(dict.fromkeys(key for _, key in c))  # one table per scene/source, every init in it
    for key in keys:
        out += [f"#### {key_title(key)}", "", "| Model | " + " | ".join(HEAD) + " |", "|---|" + "---:|" * len(HEAD)]
        for (init, k2), ms in c.items():
            if k2 != key:
                continue
            for m, d in ms.items():
                label = (
                    INIT_TITLES.get(init, init)
                    if m == "init"
                    else f"{INIT_TITLES.get(init, init)} + {METHOD_TITLES.get(m, m)}"
                )
                out.append(f"| {label} | " + " | ".join(fmt(d[k], k) for k in METRICS) + " |")
        out.append("")
    text = "\n".join(out)
    print(text)
    if args.markdown:
        from htd_refine.io.atomic import save_text

        save_text(args.markdown, text + "\n")


if __name__ == "__main__":
    main()
