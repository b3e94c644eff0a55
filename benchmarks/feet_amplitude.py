"""The amplitude table of held-out runs (issue 21, round 8): the wrists' and ankles' peak speed kept (% of the GT's,
``bench``'s ``wrist_speed_kept`` / ``ankle_speed_kept``) per (init, scene/source) cell, for several rows side by side.

Each row is ``LABEL:DIR:METHOD``: a ``benchmarks/feet_heldout.py --out DIR`` folder (its ``s<seed>.jsonl`` records)
and the method whose metrics to read (``htd_refine``, ``htd_contact_energy``, ``init``). Only tasks every row has are
used. Per cell and row: the mean kept (%) and, in brackets, the mean **shortfall** ``max(0, 100 − kept)`` per task
(the part of the GT's peak a row does not reach: a peak above the GT's, from the noise that is left, is not
amplitude). The last lines give, per row, the mean over all tasks and the share of tasks at ≥ 95 %.

    python benchmarks/feet_amplitude.py off:OFF_DIR:htd_refine on:ON_DIR:htd_contact_energy [...]
"""
from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_heldout import runs  # noqa: E402  (a --out folder's records: the one reader of them)

COLUMNS = ("ankle_speed_kept", "wrist_speed_kept")


def table(rows) -> list[str]:
    """Markdown lines of the module docstring's table; ``rows``: [(label, runs, method)]."""
    keys = set.intersection(*[{k for k, m in r.items() if meth in m} for _, r, meth in rows])
    cells = defaultdict(list)
    for k in keys:
        cells[(k[4], f"{k[2]}/{k[3]}")].append(k)
    heads = [f"{c.split('_')[0]} {lab}" for c in COLUMNS for lab, _, _ in rows]
    lines = ["| init | scene/source | tasks | " + " | ".join(heads) + " |", "|---|---|---|" + "---|" * len(heads)]
    every = defaultdict(list)
    for (init, key), ks in sorted(cells.items(), key=lambda kv: (kv[0][0] != "tram", kv[0][1])):
        out = []
        for c in COLUMNS:
            for lab, r, meth in rows:
                v = np.array([r[k][meth][c] for k in ks], float)
                every[(c, lab)].append(v)
                out.append(f"{np.nanmean(v):.1f} ({np.nanmean(np.maximum(0.0, 100.0 - v)):.1f})")
        lines.append(f"| {init} | {key} | {len(ks)} | " + " | ".join(out) + " |")
    for (c, lab), vs in every.items():
        v = np.concatenate(vs)
        lines.append(f"{c} {lab}: mean {np.nanmean(v):.1f} %, shortfall {np.nanmean(np.maximum(0, 100 - v)):.2f}, "
                     f"tasks at >= 95 %: {100 * np.mean(v >= 95):.1f} %")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", metavar="LABEL:DIR:METHOD")
    a = ap.parse_args()
    rows = []
    for spec in a.rows:
        label, folder, method = spec.split(":")
        rows.append((label, runs(folder), method))
    print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
