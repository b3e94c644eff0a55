"""Issue 27: what the cue gates (htd_refine.cues.gate) read and give, per clip, camera regime, init and seed.

    PYTHONPATH=src python benchmarks/pva_gate_values.py [--inits gvhmr,tram*0.7] [--seeds 0] \
        [--subsets cmu_131_bvh] [--max-clips 3] [--crop center] [--json OUT.json]

The benchmark's own clips (default CMU 131 × 3, 150 frames), scenes, simulated init and 2D keypoints
(``htd_refine.bench.task``, camera source ``exact``), the shipped PVA-Net, ``predict_cues(gate=...)``; prints per
clip the init's roughness r (m/s², ``init_roughness``), the camera's acceleration share RMS (m/s² per joint
vector), the share the cue carries ĉ, and the acceleration weight of each gate: ``camera`` (the default),
``full-share`` (round 2), ``adaptive`` (round 3, the r ≤ 50 m/s² rule) and ``r2-tolerant`` (a threshold-free form
tried in round 4, see :func:`gate_row`).
No refinement runs: seconds per init.
"""
from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def gate_row(cam_meta: dict, adaptive_meta: dict) -> dict:
    """The gates' acceleration weights from ``predict_cues(gate="camera")`` and ``(gate="adaptive")`` meta["gate"].

    ``r2-tolerant`` (not a setting: a form tried in round 4 and measured here) is round 2's full-share gate whose
    tolerance is the init's roughness², capped by the camera gate: ``min(g_camera, (3σ² + r²) / (3σ² + ‖A_cam‖²))``."""
    from htd_refine.cues.gate import ACC_SIGMA, MIN_GATE

    g, a = cam_meta["gate"], adaptive_meta["gate"]
    ms = g.get("camera_acc_rms", 0.0) ** 2
    e = 3 * ACC_SIGMA**2

    def clip(x):
        return 1.0 if ms < 1e-8 else max(MIN_GATE, min(1.0, x))

    r = a["init_roughness"]
    cam = g.get("acc_gate", 1.0)
    return {"roughness": r, "camera_acc_rms": ms**0.5, "carried": g.get("captured_share"), "camera": cam,
            "full-share": clip(e / (e + ms)), "adaptive": a.get("acc_gate", 1.0),
            "r2-tolerant": min(cam, clip((e + r**2) / (e + ms)))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--inits", default="tram,gvhmr,human3r")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--subsets", nargs="+", default=["cmu_131_bvh"])
    ap.add_argument("--max-clips", type=int, default=3)
    ap.add_argument("--max-frames", type=int, default=150)
    ap.add_argument("--crop", choices=("center", "head", "tail"), default="center")
    ap.add_argument("--cached-only", action="store_true")
    ap.add_argument("--min-frames", type=int, default=150)
    ap.add_argument("--scenes", default="all", help="'all' (the regimes and the historic static, moving) or a list")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from pva_camera_regimes import crop_clip, test_pool

    from htd_refine.bench import task as T
    from htd_refine.bench.init_variants import register_init_variants
    from htd_refine.bench.runner import BenchConfig
    from htd_refine.bench.scenes import CAMERA_REGIMES
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.cues.predict import predict_cues

    if not os.path.isdir(args.mocap):
        print(f"{args.mocap}: no mocap folder", file=sys.stderr)
        return 2
    inits = register_init_variants([i for i in args.inits.split(",") if i])
    scenes = CAMERA_REGIMES + ("static", "moving") if args.scenes == "all" else tuple(args.scenes.split(","))
    pool = [crop_clip(g, args.max_frames, args.crop)
            for g in test_pool(args)]
    rows = []
    print("seed init scene clip | r m/s2 | camera acc RMS | carried | camera full-share adaptive r2-tolerant")
    for seed in args.seeds:
        cfg = BenchConfig(cues="sim", seed=seed, max_frames=args.max_frames)
        for init in inits:
            for kind in scenes:
                for ci, gt in enumerate(pool):
                    body = SkeletonBody(family=gt.family)
                    scene = T.make_scene_for(gt, kind, seed, ci)
                    seq = T.simulate_init(gt, scene, init, seed, ci, body, "exact")
                    c = T.make_cues(gt, scene, seq, cfg, ci, None)  # the detections the bench feeds PVA-Net
                    s2 = seq.replace(kp2d=c.kp2d, kp2d_conf=c.kp2d_conf)
                    cam = T.refine_camera(s2)
                    p, pa = (predict_cues(s2, camera=cam, gate=g) for g in ("camera", "adaptive"))
                    row = {"seed": seed, "init": init, "scene": kind, "clip": gt.name, **gate_row(p.meta, pa.meta)}
                    rows.append(row)
                    car = "-" if row["carried"] is None else f"{row['carried']:.2f}"
                    print(f"{seed} {init:10s} {kind:16s} {ci} | {row['roughness']:6.1f} | {row['camera_acc_rms']:7.2f}"
                          f" | {car} | {row['camera']:.3f} {row['full-share']:.3f} {row['adaptive']:.3f}"
                          f" {row['r2-tolerant']:.3f}", flush=True)
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, {"command": "python benchmarks/pva_gate_values.py " + " ".join(sys.argv[1:]),
                              "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
