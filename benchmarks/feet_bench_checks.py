"""The issue-21 checks on `htd-refine bench --json` runs (several seeds), and what changed against earlier runs.

    python benchmarks/feet_bench_checks.py s0.json s1.json [--before old_s0.json old_s1.json] [--markdown OUT]
                                           [--columns fs,pops,...] [--method M] [--before-method M]

Per (init, scene/source) cell, HTD-Refine row, on the seed mean: FS within 10 % of the GT's own FS or below
the init's; penetration depth and contact height no worse than the GT's + 1 mm; floating frequency against
the GT's; pops ≤ 10 per 1,000 frames; wrist and ankle peak speed ≥ 95 % of the GT's. With ``--before``: every
metric of the HTD-Refine row before → after, "worse" only beyond seed noise (the larger |seed a − seed b| of
the two rows, at least 0.05). ``--method`` judges another method's row (e.g. ``htd_contact_energy``), and
``--before-method`` compares it with another row of the ``--before`` runs (e.g. ``htd_refine``: the term off).
The same run may be given as ``--before`` and as a run: e.g. off → on in one bench run.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from htd_refine.bench.feet import FEET_KEYS
from htd_refine.bench.tables import ordered_keys
from htd_refine.metrics import METRIC_KEYS

#: lower is better for these; the *_kept columns are judged as |100 − x|
ALL = tuple(METRIC_KEYS) + tuple(k for k in FEET_KEYS if k not in METRIC_KEYS)


def load(paths):
    out = []
    for p in paths:
        with open(p) as f:
            out.append(json.load(f))
    return out


def mean(runs, init, key, m, k):
    vals = [r.get(init, {}).get(key, {}).get(m, {}).get(k) for r in runs]
    vals = [v for v in vals if v is not None]
    return (float(np.mean(vals)), float(np.ptp(vals)) if len(vals) > 1 else 0.0) if vals else (None, 0.0)


def gt_ref(runs, k):
    vals = [(r["_meta"].get("gt_feet") or {}).get(k) for r in runs]
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def badness(k, v):
    return abs(100.0 - v) if k.endswith("_kept") else v


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--before", nargs="*", default=None)
    ap.add_argument("--markdown")
    ap.add_argument("--method", default="htd_refine", help="the method judged (e.g. htd_contact_energy)")
    ap.add_argument("--before-method", default=None, help="the --before runs' method (default: --method)")
    ap.add_argument("--columns", help="metrics shown in the before → after table (default all; 'worse' judges all)")
    a = ap.parse_args()
    runs = load(a.runs)
    inits = [k for k in runs[0] if not k.startswith("_")]
    keys = ordered_keys(runs[0], inits)
    g = {k: gt_ref(runs, k) for k in ("fs", "pen_depth", "contact_height", "float_freq", "pen_freq")}
    out = [
        f"GT's own: FS {g['fs']:.2f} mm, pen. depth {g['pen_depth']:.2f} mm, pen. freq {g['pen_freq']:.1f} %, "
        f"contact height {g['contact_height']:.2f} mm, floating {g['float_freq']:.1f} % ({len(runs)} seed(s))",
        "",
        "| init | scene/source | FS (GT ±10 % or < init) | pen. depth ≤ GT + 1 mm | contact h ≤ GT + 1 mm | float % "
        "(GT) "
        "| pops ≤ 10 /1000 | wrist / ankle speed ≥ 95 % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    yn = lambda b: "**yes**" if b else "no"  # noqa: E731
    for init in inits:
        for key in keys:
            h = {k: mean(runs, init, key, a.method, k)[0] for k in ALL}
            i = {k: mean(runs, init, key, "init", k)[0] for k in ALL}
            if h["fs"] is None:
                continue
            fs_ok = abs(h["fs"] - g["fs"]) <= 0.1 * g["fs"] or h["fs"] < i["fs"]
            out.append(
                f"| {init} | {key} | {yn(fs_ok)} ({h['fs']:.1f}; init {i['fs']:.1f}) "
                f"| {yn(h['pen_depth'] <= g['pen_depth'] + 1)} ({h['pen_depth']:.1f}; init {i['pen_depth']:.1f}) "
                f"| {yn(h['contact_height'] <= g['contact_height'] + 1)} ({h['contact_height']:.1f}; init "
                f"{i['contact_height']:.1f}) "
                f"| {h['float_freq']:.1f} (init {i['float_freq']:.1f}) "
                f"| {yn(h['pops'] <= 10)} ({h['pops']:.0f}; init {i['pops']:.0f}) "
                f"| {yn(h['wrist_speed_kept'] >= 95 and h['ankle_speed_kept'] >= 95)} "
                f"({h['wrist_speed_kept']:.0f} / {h['ankle_speed_kept']:.0f}; init {i['wrist_speed_kept']:.0f} / "
                f"{i['ankle_speed_kept']:.0f}) |"
            )
    if a.before:
        before = load(a.before)
        shown = [k for k in ALL if k in a.columns.split(",")] if a.columns else list(ALL)
        title = (f"{a.before_method or a.method} (before) → {a.method} (after), mean of seeds; "
                 "worse = beyond seed noise:")
        out += ["", title, "",
                "| init | scene/source | " + " | ".join(shown) + " | worse |", "|---|---|" + "---|" * (len(shown) + 1)]
        for init in inits:
            for key in keys:
                cells, worse = [], []
                for k in ALL:
                    b, nb = mean(before, init, key, a.before_method or a.method, k)
                    n, na = mean(runs, init, key, a.method, k)
                    if b is None or n is None:
                        if k in shown:
                            cells.append("–")
                        continue
                    if k in shown:
                        cells.append(f"{b:.2f} → {n:.2f}")
                    if badness(k, n) - badness(k, b) > max(nb, na, 0.05):
                        worse.append(k)
                out.append(f"| {init} | {key} | " + " | ".join(cells) + f" | {', '.join(worse) or 'none'} |")
    text = "\n".join(out)
    print(text)
    if a.markdown:
        open(a.markdown, "w").write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
