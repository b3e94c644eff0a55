"""Where the refined feet pop, by our own lock (issue 21, round 9): at a lock/release transition, inside a lock, or
where the GT is still and the input's evidence says the foot moves.

A pop: a foot point (toe/heel) faster than 0.2 m/s on a frame where the GT's is slower than 0.1 m/s
(:func:`htd_refine.metrics.feet.pops`). "Our lock" is the post-processing's contact-lock weight w (T,4) of the
foot points, the one its IK pins the targets with (``postproc._lock_targets``' weights, captured from the last
``postprocess`` call of the refine). Each pop foot-frame goes to the first class it fits:

* **release** / **enter**: within ``--edge`` frames (default 2) of a frame where w falls / rises through 0.5 (a lock
  released / entered; a pop near both counts as a release);
* **in_lock**: w ≥ 0.5 there (held, and still faster than 0.2 m/s);
* **partial**: 0.05 ≤ w < 0.5 (the lock blends the target with the motion);
* **unseen**: w < 0.05: the GT dips below 0.1 m/s while the speed the lock reads (keypoints' velocity cue and the
  motion's own) sees no contact; split further by the GT still run's length into ``unseen_brief`` (< ``--brief``
  frames, default 6: a swing's turning point, a toe's roll) and ``unseen_long``.

Beside the classes, ``solve``: the share of the pops where the solve's own foot (the refined motion before the
post-processing, the points the lock reads) already moves faster than 0.2 m/s (round 9: 0.9–1.0, so the pops come
from the solve and the lock does not hold them).

Settings: ``CONTACT[+FIELD=VALUE...]``, the contact term's spec (``feet_contact_energy.py``'s syntax: ``off``,
``on``, ``on@evidence=3``) then :class:`~htd_refine.optim.postproc.PostprocConfig` overrides (values as Python
literals; a rejected opt-in of :class:`~htd_refine.optim.postproc_trials.PostprocTrials` too), e.g.
``off+release_accel=3.0``. Printed per case and setting: pops per 1,000 frames, each class's
pops per 1,000 frames, and (last line) the means over the cases; ``--json`` writes them.

    PYTHONPATH=src python benchmarks/feet_pops_lock.py [--clips 0,1] [--inits tram,gvhmr]
        [--keys moving/exact,static/roots] [--seed 0] [--settings off,on] [--edge 2] [--brief 6] [--json OUT]
"""
from __future__ import annotations

import argparse
import ast
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402
from feet_contacts_diag import dev_case_arguments, dev_cases, speeds  # noqa: E402
from feet_pops_split import run_masks  # noqa: E402

from htd_refine.bench.methods import fk  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig, postproc, refine  # noqa: E402
from htd_refine.optim.postproc_trials import with_changes  # noqa: E402

CLASSES = ("release", "enter", "in_lock", "partial", "unseen_brief", "unseen_long")


def parse(spec: str):
    """(contact config, PostprocConfig overrides) of a ``CONTACT[+FIELD=VALUE...]`` setting."""
    base, *over = spec.split("+")
    return setting(base), {k: ast.literal_eval(v) for k, v in (o.split("=", 1) for o in over)}


def refine_lock(seq, body, cues, spec: str):
    """(refined sequence, the last post-processing lock weight of the four foot points (T,4))."""
    contact, pp = parse(spec)
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    rc = replace(rc, energy=replace(rc.energy, contact=contact),
                 postproc_config=with_changes(rc.postproc_config, **pp))
    out, got = refine_capturing_lock(seq, body, cues, rc)
    return out, got.get("w"), got.get("solve")


def refine_capturing_lock(seq, body, cues, rc) -> tuple:
    """(refined sequence, {"w": lock weight (T,4), "tg": lock targets (T,4,3), "solve": the contact points the lock
    reads (T,4,3), before the IK}) of the four foot points from the refine's last ``postproc._lock_targets`` call
    (an empty dict where no post-processing ran)."""
    got = {}
    inner = postproc._lock_targets

    def grab(*a, **k):
        out = inner(*a, **k)
        got.update(w=np.array(out[1][:, 4:8]), tg=out[2][:, 4:8].double().cpu().numpy(),
                   solve=np.array(a[1][:, 4:8]))
        return out

    postproc._lock_targets = grab
    try:
        out = refine(seq, body, cues, rc).sequence
    finally:
        postproc._lock_targets = inner
    return out, got


def lock_split(pred_feet, gt_feet, fps, w, edge: int = 2, brief: int = 6, solve_feet=None) -> tuple[float, dict]:
    """(pops per 1,000 frames over the 4 points, {class: pops per 1,000 frames, "solve": share}) for lock weights
    w (T,4); ``solve_feet`` (T,4,3): the solve's feet before the post-processing (None: no "solve" share)."""
    vp, vg = speeds(pred_feet, fps), speeds(gt_feet, fps)
    still = vg < 0.1
    pop = (vp > 0.2) & still
    locked = w >= 0.5
    down, up = np.zeros_like(locked), np.zeros_like(locked)
    down[1:], up[1:] = locked[:-1] & ~locked[1:], ~locked[:-1] & locked[1:]
    near_down, near_up = np.zeros_like(locked), np.zeros_like(locked)
    for s in range(-edge, edge + 1):  # frames within ``edge`` of a crossing (either side)
        near_down |= _shift(down, s)
        near_up |= _shift(up, s)
    short, _ = run_masks(still, 0, brief)
    left, out = pop.copy(), {}
    for name, mask in (("release", near_down), ("enter", near_up), ("in_lock", locked), ("partial", w >= 0.05),
                       ("unseen_brief", short), ("unseen_long", np.ones_like(pop))):
        out[name] = 1000.0 * float((left & mask).sum()) / pop.shape[0]
        left &= ~mask
    if solve_feet is not None:
        out["solve"] = float((speeds(solve_feet, fps)[pop] > 0.2).mean()) if pop.any() else float("nan")
    return 1000.0 * float(pop.sum()) / pop.shape[0], out


def _shift(x: np.ndarray, s: int) -> np.ndarray:
    """x shifted by s frames along axis 0, zero-filled (no wrap-around)."""
    y = np.zeros_like(x)
    if s == 0:
        return x.copy()
    if s > 0:
        y[s:] = x[:-s]
    else:
        y[:s] = x[-s:]
    return y


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/roots")
    ap.add_argument("--settings", default="off,on")
    ap.add_argument("--edge", type=int, default=2)
    ap.add_argument("--brief", type=int, default=6)
    ap.add_argument("--json")
    a = ap.parse_args()
    torch.set_num_threads(1)
    specs = a.settings.split(",")
    rows = []
    print("clip init key setting | pops/1k | " + " ".join(f"{c:>12s}" for c in CLASSES) + " | solve")
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        for s in specs:
            out, w, solve = refine_lock(seq, body, cues, s)
            feet = fk(body, out)[1]
            w = np.zeros(feet.shape[:2]) if w is None else w  # no post-processing ran: no lock
            rate, cls = lock_split(feet, gt.feet, gt.fps, w, a.edge, a.brief, feet if solve is None else solve)
            rows.append({"clip": ci, "init": init, "key": key, "setting": s, "pops": rate, **cls})
            print(f"{ci} {init:5s} {key:13s} {s:24s} | {rate:7.1f} | "
                  + " ".join(f"{cls[c]:12.1f}" for c in CLASSES) + f" | {cls['solve']:5.2f}", flush=True)
    print("mean over the cases (pops per 1,000 frames, by class)")
    for s in specs:
        r = [x for x in rows if x["setting"] == s]
        print(f"{s:24s} | {np.mean([x['pops'] for x in r]):7.1f} | "
              + " ".join(f"{np.mean([x[c] for x in r]):12.1f}" for c in CLASSES)
              + f" | {np.nanmean([x['solve'] for x in r]):5.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
