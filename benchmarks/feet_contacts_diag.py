"""Why the refined feet pop on the dev pool (issue 21): the contact detector against the GT's contacts.

For a few dev-pool clips (``htd-refine bench``'s simulation: same seeds, cues and inits), refine with the
post-processing off, then run the post-processing's contact detector (:func:`htd_refine.optim.postproc._lock_weights`
and the ground contacts) on that motion and compare it to the GT's still foot points (toe/heel slower than
0.1 m/s, the pops' reference). Prints, per (clip, init, scene/source): the detector's recall (GT-still
foot-frames it locks, weight ≥ 0.5) and precision, the refined speed on the GT-still frames it misses and on
those it holds, before and after the post-processing, and the pops (per 1,000 frames) before/after.

    python benchmarks/feet_contacts_diag.py [--clips 0,1] [--inits tram,gvhmr] [--keys moving/exact] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np
import torch

from htd_refine.bench.methods import fk
from htd_refine.bench.runner import BenchConfig, cue_ranges
from htd_refine.bench.task import make_cues, make_scene_for, simulate_init
from htd_refine.body import pose_sequence
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.commands.bench import dev_pools
from htd_refine.metrics.feet import pops
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.postproc import PostprocConfig, _ground_contacts, _lock_weights


def detector(body, seq, cues, config: PostprocConfig) -> np.ndarray:
    """(T,4) lock weight (max across / along the ray) of the foot points on a refined sequence."""
    with torch.no_grad():
        o = pose_sequence(body, seq)
        R = torch.as_tensor(np.asarray(seq.R_w2c), dtype=o.coco17.dtype)
        t = torch.as_tensor(np.asarray(seq.t_w2c), dtype=o.coco17.dtype)
        vel = None if cues.vel is None else torch.as_tensor(cues.vel, dtype=o.coco17.dtype)
        P, speed, p, pd = _lock_weights(o, seq.fps, R, t, vel, config)
        P_np = P.double().numpy()
        p, pd, _, _ = _ground_contacts(P_np, p, pd, seq.fps, config)
    return torch.maximum(p, pd)[:, 4:8].double().numpy()


def speeds(feet: np.ndarray, fps: float) -> np.ndarray:
    v = np.linalg.norm(np.diff(feet, axis=0), axis=-1) * fps
    return np.concatenate((v[:1], v), 0)


def dev_case_arguments(ap, keys: str) -> None:
    """The dev-pool case options shared by the feet benchmarks (clips, inits, scene/camera keys, seed)."""
    ap.add_argument("--clips", default="0,1")
    ap.add_argument("--inits", default="tram,gvhmr")
    ap.add_argument("--keys", default=keys)
    ap.add_argument("--seed", type=int, default=0)


def dev_cases(a):
    """(clip index, init, key, gt, scene, seq, cues, body) of the dev pool (6 clips x 240 frames, simulated cues)
    for the options of :func:`dev_case_arguments`, in the order clip, key, init."""
    test, train = dev_pools(None, 6, 6, 240)
    cfg = BenchConfig(scenes=("static", "moving"), seed=a.seed, cues="sim")
    ranges = cue_ranges(train, cfg)
    body = SkeletonBody(family=test[0].family)
    for ci in [int(c) for c in a.clips.split(",")]:
        gt = test[ci]
        for key in a.keys.split(","):
            kind, source = key.split("/")
            scene = make_scene_for(gt, kind, a.seed, ci)
            for init in a.inits.split(","):
                seq = simulate_init(gt, scene, init, a.seed, ci, body, source)
                yield ci, init, key, gt, scene, seq, make_cues(gt, scene, seq, cfg, ci, ranges), body


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/exact")
    a = ap.parse_args()
    torch.set_num_threads(1)
    ppc = PostprocConfig()
    print("clip init key | recall prec | v_missed v_held (no pp) | v_missed v_held (pp) | pops nopp pp | GT-still %")
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        rc = RefineConfig(solver=SolverConfig(method="lm", iters=1500), progress=False)
        r0 = refine(seq, body, cues, replace(rc, postproc=False)).sequence
        r1 = refine(seq, body, cues, rc).sequence
        f0, f1 = fk(body, r0)[1], fk(body, r1)[1]
        still = speeds(gt.feet, gt.fps) < 0.1
        w = detector(body, r0, cues, ppc)
        held = w >= 0.5
        v0, v1 = speeds(f0, gt.fps), speeds(f1, gt.fps)
        miss, hit = still & ~held, still & held
        rec = hit.sum() / max(still.sum(), 1)
        prec = (held & still).sum() / max(held.sum(), 1)
        med = lambda v, m: float(np.median(v[m])) if m.any() else float("nan")  # noqa: E731
        print(f"{ci} {init:5s} {key:13s} | {rec:5.2f} {prec:5.2f} | {med(v0, miss):.3f} {med(v0, hit):.3f} | "
              f"{med(v1, miss):.3f} {med(v1, hit):.3f} | {pops(f0, gt.feet, gt.fps):5.0f} "
              f"{pops(f1, gt.feet, gt.fps):5.0f} | {100 * still.mean():4.1f}  [{gt.name}]", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
