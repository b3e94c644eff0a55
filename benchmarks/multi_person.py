#!/usr/bin/env python3
"""Two people, one camera: refining them together (``optim.multi.refine_people``) against one by one.

The scene of ``tests/optim/test_multi.py``: two synthetic walkers, one static or hand-held camera,
the second person entering at frame 20, TRAM-like inits on one estimated camera, simulated
PVA-Net cues. ``--layout-scale S`` multiplies the init's world layout (camera centres and
pelvises about the first camera) by S, so the scale calibration has work to do.

Prints per person WA-MPJPE (mm) and jitter (m/s³) of the init, alone and together, the scales,
and the error of the distance between the two pelvises (mm): what a shared world should get right.

Usage: python benchmarks/multi_person.py [--scene static|moving] [--layout-scale 1.3] [--iters 300]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.helpers


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="moving", choices=("static", "moving"))
    ap.add_argument("--layout-scale", type=float, default=1.3)
    ap.add_argument("--iters", type=int, default=300)
    args = ap.parse_args(argv)
    from htd_refine.body import pose_sequence
    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim.multi import apply_shared_scale, refine_people, shared_camera
    from tests.helpers import multi as tm  # the scene builder of tests/optim/test_multi.py

    gts, seqs, cues, _ = tm.two_walkers(args.scene)
    if args.layout_scale != 1.0:
        seqs, _ = apply_shared_scale(seqs, shared_camera(seqs), args.layout_scale, tm.BODY)
    cfg = RefineConfig(solver=SolverConfig(iters=args.iters), progress=False)
    alone = [refine(s, tm.BODY, c, cfg) for s, c in zip(seqs, cues)]
    res = refine_people(seqs, tm.BODY, cues, cfg)

    def gap(a, b):
        pa = pose_sequence(tm.BODY, a).joints[tm.START_B:, 0].double().numpy()
        pb = pose_sequence(tm.BODY, b).joints[:, 0].double().numpy()
        ga, gb = gts[0].joints[tm.START_B:, 0], gts[1].joints[:, 0]
        return 1000 * float(np.abs(np.linalg.norm(pa - pb, axis=-1) - np.linalg.norm(ga - gb, axis=-1)).mean())

    print(f"scene {args.scene}, layout scale x{args.layout_scale:g}, {args.iters} iterations")
    for i, (gt, a, b, s) in enumerate(zip(gts, alone, res.people, seqs)):
        (e0, j0), (ea, ja), (eb, jb) = tm._metrics(gt, s), tm._metrics(gt, a.sequence), tm._metrics(gt, b.sequence)
        print(f"person {i}: WA-MPJPE init {e0:.1f} / alone {ea:.1f} / together {eb:.1f} mm; jitter {j0:.1f} / {ja:.1f} "
              "/ "
              f"{jb:.1f} m/s^3; scale alone {a.scale:.4f}")
    print(f"pooled scale {res.scale:.4f} (true correction {1 / args.layout_scale:.4f}) "
          f"{res.scale_info.get('reason', '')}")
    print(f"inter-person distance error: init {gap(*seqs):.1f} / alone {gap(alone[0].sequence, alone[1].sequence):.1f} "
          "/ "
          f"together {gap(res.people[0].sequence, res.people[1].sequence):.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
