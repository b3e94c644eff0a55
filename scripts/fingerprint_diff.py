#!/usr/bin/env python3
"""How much two ``scripts/layout_fingerprint.py --out`` folders differ, where the fingerprint says they do.

    python scripts/fingerprint_diff.py OLD_OUT NEW_OUT [--top 8]

For each npz in both: the largest absolute difference of each float array (and the array's scale). For each
JSON (reports, metrics, ``bench --json``): every numeric leaf that differs, as a relative difference, the
largest ``--top`` of them per file, skipping timing fields (the fingerprint's VOLATILE names). Images and
videos are only said to differ or not.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from layout_fingerprint import VOLATILE  # noqa: E402


def _leaves(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            if not any(s in str(k).lower() for s in VOLATILE):
                yield from _leaves(v, f"{path}.{k}" if path else str(k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, float(x)


def _load_json(p: Path):
    if p.suffix == ".jsonl":
        return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    return json.loads(p.read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--top", type=int, default=8)
    a = ap.parse_args(argv)
    for p in sorted(a.old.rglob("*")):
        q = a.new / p.relative_to(a.old)
        if not p.is_file() or not q.is_file():
            continue
        rel = p.relative_to(a.old)
        if p.suffix == ".npz":
            A, B = np.load(p), np.load(q)
            rows = []
            for k in A.files:
                x, y = A[k], B[k] if k in B.files else None
                if y is None or x.shape != y.shape or x.dtype.kind not in "fc":
                    if y is None or x.shape != y.shape or not np.array_equal(x, y):
                        rows.append(f"{k}: differs (shape/type)")
                    continue
                d = float(np.nanmax(np.abs(x.astype(np.float64) - y))) if x.size else 0.0
                if d > 0:
                    rows.append(f"{k}: max |diff| {d:.3g} (max |value| {float(np.nanmax(np.abs(x))):.3g})")
            print(f"{rel}: " + ("identical arrays" if not rows else "; ".join(rows)))
        elif p.suffix in (".json", ".jsonl"):
            old, new = dict(_leaves(_load_json(p))), dict(_leaves(_load_json(q)))
            diffs = []
            for k, v in old.items():
                w = new.get(k)
                if w is None or v == w:
                    continue
                r = abs(w - v) / max(abs(v), 1e-12) if math.isfinite(v) and math.isfinite(w) else math.inf
                diffs.append((r, k, v, w))
            diffs.sort(reverse=True)
            head = ", ".join(f"{k} {v:.6g} -> {w:.6g} ({100 * r:+.4f} %)" for r, k, v, w in diffs[:a.top])
            print(f"{rel}: {len(diffs)} of {len(old)} numbers differ" + (f"; largest: {head}" if diffs else ""))
        else:
            same = p.read_bytes() == q.read_bytes()
            print(f"{rel}: {'identical' if same else 'bytes differ'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
