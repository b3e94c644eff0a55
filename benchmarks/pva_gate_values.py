"""Issue 27: the camera-share gate's acceleration weight (htd_refine.cues.gate) per clip and camera regime.

    PYTHONPATH=src python benchmarks/pva_gate_values.py [--init gvhmr] [--seed 0] [--mocap ../shared/data/mocap]

The benchmark's own clips (CMU 131 × 3, 150 frames), scenes, simulated init and 2D keypoints
(``htd_refine.bench.task``), the shipped PVA-Net, ``predict_cues(gate="all")``; prints
(``meta["gate"]["acc_gate"]``, ``meta["gate"]["gate"]``) per clip — the camera-share gate on the acceleration
and the keypoint-consistency gate (1 = the cue untouched) — for every regime and the historic scenes.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--init", default="gvhmr")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench import task as T
    from htd_refine.bench.gt_cache import load_gt_pool
    from htd_refine.bench.runner import BenchConfig, crop_gt
    from htd_refine.bench.scenes import CAMERA_REGIMES
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.cues.predict import predict_cues

    pool = [crop_gt(g, 150) for g in load_gt_pool(args.mocap, ["cmu_131_bvh"], 3, progress=False)]
    cfg = BenchConfig(cues="sim", seed=args.seed, max_frames=150)
    for kind in CAMERA_REGIMES + ("static", "moving"):
        out = []
        for ci, gt in enumerate(pool):
            body = SkeletonBody(family=gt.family)
            scene = T.make_scene_for(gt, kind, args.seed, ci)
            seq = T.simulate_init(gt, scene, args.init, args.seed, ci, body, "exact")
            c = T.make_cues(gt, scene, seq, cfg, ci, None)  # the simulated detections the bench feeds PVA-Net
            p = predict_cues(seq.replace(kp2d=c.kp2d, kp2d_conf=c.kp2d_conf), gate="all")
            out.append((round(p.meta["gate"]["acc_gate"], 3), round(p.meta["gate"].get("gate", 1.0), 3)))
        print(f"{kind:16s} {out}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
