"""Batch throughput: ``htd-refine batch`` with 2 workers vs 1 on N inputs of F frames (items/min, speedup).

    PYTHONPATH=src python benchmarks/batch_speed.py                       # 20 inputs x 300 frames, refine defaults
    PYTHONPATH=src python benchmarks/batch_speed.py --iters 300 --json /tmp/batch_speed.json
    PYTHONPATH=src python benchmarks/batch_speed.py --solver lm

Inputs: synthetic walks (generic npz with 2D keypoints, a static camera, HMR-like noise), one
seed each, so every item is the same amount of work. Each configuration runs the batch command
end to end (``run_batch``: spawn workers, one torch thread each, PVA-Net cues, refinement, atomic
writes, the manifest) into a fresh folder; then a second run over the finished folder times the
resume check (every output validated and skipped). The target (issue 16) is a speedup of at least
1.7 on a 2-core machine; it is only meaningful when nothing else runs (say "loaded" otherwise:
``loadavg`` is printed before and after).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def make_inputs(folder: Path, n: int, frames: int) -> list[str]:
    import torch

    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.body import SkeletonBody
    from htd_refine.conventions import project, world_to_camera

    body = SkeletonBody("smplx")
    paths = []
    for i in range(n):
        rng = np.random.default_rng(1000 + i)
        gt = gt_from_params(body, *synthetic_walk_params(frames, 30.0, rng), fps=30.0)
        R = np.tile(np.diag([1.0, -1.0, -1.0]), (frames, 1, 1))
        t = -np.einsum("tij,j->ti", R, np.array([0.0, 1.2, 25.0]))
        K = np.array([[3000.0, 0, 960], [0, 3000, 540], [0, 0, 1]])
        cam = world_to_camera(torch.as_tensor(gt.coco17), torch.as_tensor(R), torch.as_tensor(t))
        kp = project(cam, torch.as_tensor(K)).numpy() + rng.normal(0, 2.0, (frames, 17, 2))
        p = folder / f"clip{i:03d}" / "walk.npz"
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez(p, global_orient=gt.global_orient + rng.normal(0, 0.02, (frames, 3)),
                 body_pose=gt.body_pose + rng.normal(0, 0.03, gt.body_pose.shape),
                 transl=gt.transl + rng.normal(0, 0.015, (frames, 3)), R_w2c=R, t_w2c=t, K=K, fps=30.0, family="smplx",
                 image_size=np.array([1920, 1080]), kp2d=kp, kp2d_conf=np.ones((frames, 17)))
        paths.append(str(p))
    return paths


def refine_options(iters: int, solver: str) -> dict:
    import argparse as ap

    from htd_refine.commands import batch as batch_cmd

    p = ap.ArgumentParser()
    batch_cmd.add_arguments(p)
    a = p.parse_args(["x", "-o", "y", "--iters", str(iters), "--solver", solver, "--quiet"])
    return {k: getattr(a, k) for k in a._refine_dests}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--items", type=int, default=20)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--iters", type=int, default=1500, help="refine --iters (default: refine's 1500)")
    ap.add_argument("--solver", default="adam", choices=("adam", "lm"))
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--keep", help="keep inputs/outputs under this folder")
    a = ap.parse_args(argv)
    from htd_refine.batch import run_batch

    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="htd_batch_speed_"))
    root.mkdir(parents=True, exist_ok=True)
    inputs = make_inputs(root / "in", a.items, a.frames)
    opts = refine_options(a.iters, a.solver)
    res = {"items": a.items, "frames": a.frames, "iters": a.iters, "solver": a.solver, "cpus": os.cpu_count(),
           "loadavg_before": os.getloadavg(), "runs": {}}
    for w in a.workers:
        out = root / f"out_w{w}"
        shutil.rmtree(out, ignore_errors=True)
        c0 = os.times()
        t0 = time.perf_counter()
        r = run_batch(inputs, out, opts, workers=w, progress=False)
        wall = time.perf_counter() - t0
        c1 = os.times()
        ok = r.counts.get("ok", 0)
        t1 = time.perf_counter()
        r2 = run_batch(inputs, out, opts, workers=w, progress=False)
        skip = time.perf_counter() - t1
        res["runs"][str(w)] = {
            "wall_s": wall,
            "items_per_min": ok / wall * 60,
            "ok": ok,
            "children_cpu_s": (c1.children_user + c1.children_system) - (c0.children_user + c0.children_system),
            "item_seconds_mean": float(np.mean([x["seconds"] for x in r.rows if x.get("seconds")])),
            "resume_skip_s": skip,
            "resume_skipped": r2.counts.get("skipped", 0),
        }
        print(f"workers={w}: {ok}/{a.items} ok in {wall:.1f} s = {ok / wall * 60:.2f} items/min; "
              f"resume check {skip:.3f} s for {r2.counts.get('skipped', 0)} items", flush=True)
    if "1" in res["runs"] and "2" in res["runs"]:
        res["speedup_2_vs_1"] = res["runs"]["1"]["wall_s"] / res["runs"]["2"]["wall_s"]
        print(f"speedup 2 vs 1 workers: {res['speedup_2_vs_1']:.2f}x (target >= 1.7x)")
    res["loadavg_after"] = os.getloadavg()
    print(f"loadavg before {res['loadavg_before']}, after {res['loadavg_after']} on {os.cpu_count()} CPUs")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2))
    if not a.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
