"""Speed of the bodies on the optimizer's hot path: forward and forward+backward, 1,000 frames.

    PYTHONPATH=src python benchmarks/body_speed.py [--frames 1000] [--threads 2] [--repeats 7]

Bodies: the open :class:`SkeletonBody` and :class:`SMPLBody` on a synthetic full-size
SMPL-like model (6,890 vertices, 24 joints, ~4 non-zero skinning weights per vertex,
207 posedirs; random numbers, not a human), once with the built-in COCO-17 fallback
(9 skinned vertices) and once with a dense-support COCO regressor (17 rows × 20 vertices,
like the regressors GVHMR/WHAM ship). Targets on 2 CPU threads: skeleton ≤ 10 ms
forward, ≤ 30 ms forward+backward; SMPLBody within 10× of the skeleton.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from htd_refine.body import SkeletonBody  # noqa: E402
from htd_refine.body.smpl import COCO17_FROM_JOINTS, SMPLBody  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from tests.helpers.smpl_makers import synthetic_model_arrays  # noqa: E402  (test-only model maker)


def timed(fn, repeats: int) -> tuple[float, float]:
    """Best wall time and median process CPU time of ``fn()``, ms, after one warm-up call.

    The best of N is the figure least disturbed by other processes on a shared machine;
    the CPU time (all threads of this process) shows how much work a call really is.
    """
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return min(wall), statistics.median(cpu)


def bench_body(body, T: int, repeats: int, n_pose: int = 69):
    g = torch.Generator().manual_seed(0)
    dt = body.dtype
    go = (torch.randn(T, 3, generator=g) * 0.5).to(dt).requires_grad_(True)
    bp = (torch.randn(T, n_pose, generator=g) * 0.3).to(dt).requires_grad_(True)
    tr = torch.randn(T, 3, generator=g).to(dt).requires_grad_(True)
    nb = body.num_betas
    betas = torch.zeros(nb, dtype=dt).requires_grad_(True) if nb else None

    def fwd():
        with torch.no_grad():
            body(go, bp, tr, betas)

    def fwd_bwd():
        o = body(go, bp, tr, betas)
        loss = o.joints.square().sum() + o.coco17.square().sum() + o.feet.square().sum() + o.rotmats.sum()
        loss.backward()

    return timed(fwd, repeats), timed(fwd_bwd, repeats)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        arr = synthetic_model_arrays("smpl", num_vertices=6890, num_shape=10, nnz_weights=4, joint_support=30, seed=0)
        np.savez(Path(tmp) / "smpl_like.npz", **arr)
        # A regressor like the shipped ones: each keypoint averages 20 vertices around the
        # joint it sits on (face keypoints on the head).
        rng = np.random.default_rng(0)
        reg = np.zeros((17, 6890))
        anchor = {k: 15 for k in range(5)} | COCO17_FROM_JOINTS
        for k in range(17):
            pool = np.flatnonzero(arr["owner"] == anchor[k])
            reg[k, rng.choice(pool, 20, replace=False)] = 1 / 20
        np.save(Path(tmp) / "coco.npy", reg)
        bodies = [
            ("SkeletonBody", SkeletonBody(family="smpl")),
            ("SMPLBody (fallback COCO)", SMPLBody(Path(tmp) / "smpl_like.npz", family="smpl")),
            ("SMPLBody (COCO regressor)", SMPLBody(Path(tmp) / "smpl_like.npz", family="smpl",
                                                   coco_regressor=Path(tmp) / "coco.npy")),
        ]
        load0 = os.getloadavg()[0]
        rows = []
        for name, body in bodies:
            (f, fc), (fb, fbc) = bench_body(body, args.frames, args.repeats)
            extra = (f"{body.num_sparse_vertices} support vertices, {body.num_keypoint_pairs} keypoint-joint pairs"
                     if isinstance(body, SMPLBody) else "rigid keypoints")
            rows.append((name, f, fb, fc, fbc, extra))

    print(f"machine: {platform.processor() or platform.machine()} | {os.cpu_count()} cores | "
          f"torch {torch.__version__} | {torch.get_num_threads()} threads | {args.frames} frames, float32 | "
          f"best wall of {args.repeats} (CPU: median process time) | load avg {load0:.1f} -> {os.getloadavg()[0]:.1f}")
    base_f, base_fb = rows[0][1], rows[0][2]
    print(f"{'body':26s} {'fwd ms':>8s} {'fwd+bwd ms':>11s} {'fwd CPU':>8s} {'f+b CPU':>8s} "
          f"{'x skel f':>9s} {'x skel fb':>10s}  notes")
    for name, f, fb, fc, fbc, extra in rows:
        print(f"{name:26s} {f:8.2f} {fb:11.2f} {fc:8.2f} {fbc:8.2f} {f / base_f:9.2f} {fb / base_fb:10.2f}  {extra}")


if __name__ == "__main__":
    main()
