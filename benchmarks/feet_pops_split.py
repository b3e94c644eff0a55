"""What the remaining pops are (issue 21, round 4): each pop of the refined feet against the GT, by cause.

A pop: a foot point (toe/heel) faster than 0.2 m/s on a frame where the GT's is slower than 0.1 m/s
(:func:`htd_refine.metrics.feet.pops`). Each pop foot-frame of the dev pool (``feet_contacts_diag.dev_cases``) goes
to the first class it fits:

* **brief**: the GT's still run there is shorter than ``--brief`` frames (default 6: a swinging foot's turning
  point or a toe's roll, where the GT's point dips below 0.1 m/s for a moment; no planted foot);
* **edge**: within ``--edge`` frames (default 2) of the end of the GT's still run (onset / offset of a contact,
  where the truth's foot already decelerates or lifts);
* **init**: the init's own point pops there too (faster than 0.2 m/s);
* **missed**: inside the GT's stance but the contact term does not hold it (p < 0.5; the detector misses it);
* **held**: held (p ≥ 0.5) and still faster than 0.2 m/s (the term loses to the cues or the post-processing).

Printed per (clip, init, key, setting): the pops per 1,000 frames and each class's share. The contact term's p is
the one the setting's term computes (the ``--p-from`` setting's for a setting without a term, e.g. ``off``).

    python benchmarks/feet_pops_split.py [--clips 0,1] [--inits tram,gvhmr] [--keys moving/exact,static/roots]
        [--seed 2] [--settings off,on] [--p-from on] [--edge 2] [--brief 6]
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402
from feet_contacts_diag import dev_case_arguments, dev_cases, speeds  # noqa: E402

from htd_refine.bench.methods import fk  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig, energy_contact, refine  # noqa: E402

CLASSES = ("brief", "edge", "init", "missed", "held")


def refine_capture(seq, body, cues, contact):
    """(refined sequence, the contact term's p (T,4) or None)."""
    got = {}
    orig = energy_contact.make_contact_term

    def grab(*a, **k):
        got["term"] = orig(*a, **k)
        return got["term"]

    energy_contact.make_contact_term = grab
    try:
        rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
        out = refine(seq, body, cues, replace(rc, energy=replace(rc.energy, contact=contact))).sequence
    finally:
        energy_contact.make_contact_term = orig
    term = got.get("term")
    return out, None if term is None else term.p.double().numpy()


def run_masks(still: np.ndarray, k: int, brief: int) -> tuple[np.ndarray, np.ndarray]:
    """(brief, edge) (T,N) bool: still frames in runs shorter than ``brief`` frames; still frames within k frames
    of their (longer) run's first or last frame."""
    short, edge = np.zeros_like(still), np.zeros_like(still)
    for n in range(still.shape[1]):
        r = still[:, n].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], r, [0]))))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a < brief:
                short[a:b, n] = True
                continue
            edge[a:min(b, a + k), n] = True
            edge[max(a, b - k):b, n] = True
    return short, edge


def split(pred_feet, init_feet, gt_feet, fps, p, edge: int, brief: int = 6) -> tuple[float, dict]:
    """(pops per 1,000 frames over the 4 points, {class: share of the pops})."""
    vp, vi, vg = speeds(pred_feet, fps), speeds(init_feet, fps), speeds(gt_feet, fps)
    still = vg < 0.1
    pop = (vp > 0.2) & still
    cls = {}
    left = pop.copy()
    short, near = run_masks(still, edge, brief)
    for name, mask in (("brief", short), ("edge", near), ("init", vi > 0.2), ("missed", p < 0.5),
                       ("held", np.ones_like(pop))):
        cls[name] = left & mask
        left = left & ~mask
    n = max(int(pop.sum()), 1)
    return 1000.0 * pop.sum() / pop.shape[0], {k: float(v.sum()) / n for k, v in cls.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/roots")
    ap.add_argument("--settings", default="off,on")
    ap.add_argument("--p-from", default="on")
    ap.add_argument("--edge", type=int, default=2)
    ap.add_argument("--brief", type=int, default=6)
    a = ap.parse_args()
    torch.set_num_threads(1)
    specs = a.settings.split(",")
    tot = {s: [[], {c: [] for c in CLASSES}] for s in specs}
    print("clip init key setting | pops/1k | " + " ".join(f"{c:>7s}" for c in CLASSES))
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        f_init = fk(body, seq)[1]
        runs = {s: refine_capture(seq, body, cues, setting(s)) for s in specs}
        p_ref = next((p for _, p in runs.values() if p is not None), None)
        if p_ref is None:
            p_ref = refine_capture(seq, body, cues, setting(a.p_from))[1]
        for s, (out, p) in runs.items():
            rate, sh = split(fk(body, out)[1], f_init, gt.feet, gt.fps, p if p is not None else p_ref, a.edge,
                             a.brief)
            tot[s][0].append(rate)
            for c in CLASSES:
                tot[s][1][c].append(sh[c] * rate)
            print(f"{ci} {init:5s} {key:13s} {s:18s} | {rate:7.1f} | "
                  + " ".join(f"{100 * sh[c]:6.0f}%" for c in CLASSES), flush=True)
    print("mean (pops/1k by class)")
    for s in specs:
        print(f"{s:18s} | {np.mean(tot[s][0]):7.1f} | " + " ".join(f"{np.mean(tot[s][1][c]):7.1f}" for c in CLASSES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
