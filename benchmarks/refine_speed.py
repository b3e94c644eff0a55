"""Wall time, CPU time, final energy and peak memory of refine() with the paper's Adam and the LM solver.

    PYTHONPATH=src python benchmarks/refine_speed.py --frames 300 1000 3000 10000 --threads 2
    PYTHONPATH=src python benchmarks/refine_speed.py --e2e 1000      # `htd-refine refine` end to end

Each (size, solver) runs in a fresh subprocess so that its peak RSS (``ru_maxrss``) is its own;
"peak Δ" is that peak minus the RSS after imports and building the inputs (the solver's own
footprint). Inputs: the synthetic walk of tests/optim/test_refine.py with HMR-like per-frame
jitter (0.03 rad pose, 0.02 rad orientation, 1.5 cm root), exact cues from the clean motion,
the default energy (E_jerk on all joints + feet) and the default post-processing (contact lock
+ IK: L-BFGS ≤ 100 iterations with Adam, banded GN with LM). Times are of the whole refine()
call (scale calibration, camera policy, optimisation, post-processing). Adam runs up to
``--adam-max-frames`` (default 3,000): 1,500 iterations at 10,000 frames is ~10 minutes here.

``--e2e N`` writes an N-frame generic npz (the same walk, with its 2D keypoints) and times
``htd-refine refine IN -o OUT --solver lm`` as a subprocess from process start to the written
npz (reading, PVA-Net cues from the keypoints, refinement, writing).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def current_rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return float("nan")


def make_inputs(frames: int):
    sys.path.insert(0, str(ROOT))  # tests.helpers
    from htd_refine.body.skeleton import SkeletonBody
    from tests.helpers.walks import exact_cues, make_walk  # the synthetic walk used by the tests

    body = SkeletonBody("smpl")
    clean = make_walk(frames)
    noisy = make_walk(frames, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    return body, clean, noisy, exact_cues(body, clean)


def run_one(frames: int, solver: str, threads: int, postproc: bool, device: str, iters: int) -> dict:
    import torch

    from htd_refine.optim import RefineConfig, SolverConfig, refine

    torch.set_num_threads(threads)
    body, _, noisy, cues = make_inputs(frames)
    body = body.to(device)
    base_rss = current_rss_mb()
    c0, t0 = time.process_time(), time.perf_counter()
    res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(method=solver, iters=iters), postproc=postproc,
                                                 progress=False, device=device))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {
        "frames": frames, "solver": solver, "threads": threads, "device": device, "postproc": postproc,
        "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "ms_per_frame": round(1000 * wall / frames, 3),
        "iters": res.iters, "energy_before_postproc": res.final_before_postproc["total"],
        "energy_final": res.final["total"], "timings_s": {k: round(v, 3) for k, v in res.timings_s.items()},
        "peak_rss_mb": round(rss_mb(), 1), "peak_delta_mb": round(rss_mb() - base_rss, 1),
        "load_avg_1min": os.getloadavg()[0],
    }
    if solver == "lm":
        out["lm_stop"] = res.solver.get("stop")
        out["lm_full_iters"] = res.solver.get("full_iters")
        out["lm_seconds_per_step"] = [round(v, 2) for v in res.history.get("seconds", [])]
    out["ik"] = {k: res.contact.get(k) for k in ("ik_iters", "ik_full_iters", "ik_stop")}
    if device.startswith("cuda"):
        out["cuda_peak_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def run_e2e(frames: int, threads: int) -> dict:
    import numpy as np

    from htd_refine.io.npz import save_sequence_npz

    _, clean, noisy, cues = make_inputs(frames)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "walk.npz"
        conf = np.full((frames, 17), 0.9, np.float32)
        save_sequence_npz(src, noisy.replace(kp2d=np.asarray(cues.kp2d, np.float32), kp2d_conf=conf))
        out = Path(tmp) / "out.npz"
        cmd = [sys.executable, "-m", "htd_refine.cli", "refine", str(src), "-o", str(out), "--solver", "lm",
               "--threads", str(threads), "--quiet"]
        t0 = time.perf_counter()
        proc = subprocess.run(["/usr/bin/time", "-f", "%U %S %M"] + cmd, capture_output=True, text=True,
                              env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
        wall = time.perf_counter() - t0
        if proc.returncode:
            raise SystemExit(proc.stderr[-2000:])
        if not out.exists():
            raise SystemExit(f"{out} was not written")
        user, sys_, maxrss = proc.stderr.strip().splitlines()[-1].split()
        return {
            "frames": frames,
            "threads": threads,
            "wall_s": round(wall, 2),
            "cpu_s": round(float(user) + float(sys_), 2),
            "peak_rss_mb": round(int(maxrss) / 1024, 1),
            "load_avg_1min": os.getloadavg()[0],
        }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, nargs="+", default=[300, 1000, 3000, 10000])
    p.add_argument("--solvers", nargs="+", default=["adam", "lm"])
    p.add_argument("--adam-max-frames", type=int, default=3000)
    p.add_argument("--iters", type=int, default=1500, help="Adam iterations (paper: 1500)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-postproc", action="store_true")
    p.add_argument("--e2e", type=int, metavar="FRAMES", help="time `htd-refine refine --solver lm` end to end instead")
    p.add_argument("--json", metavar="PATH", help="also write the results here")
    p.add_argument("--one", nargs=2, metavar=("FRAMES", "SOLVER"), help=argparse.SUPPRESS)  # internal
    args = p.parse_args(argv)
    if args.one is not None:
        r = run_one(int(args.one[0]), args.one[1], args.threads, not args.no_postproc, args.device, args.iters)
        print(json.dumps(r))
        return 0
    if args.e2e:
        r = run_e2e(args.e2e, args.threads)
        print(f"htd-refine refine --solver lm, {r['frames']} frames, {r['threads']} threads: {r['wall_s']} s wall "
              f"(process start to written npz), {r['cpu_s']} s CPU, peak RSS {r['peak_rss_mb']} MB, "
              f"load {r['load_avg_1min']:.1f}", flush=True)
        results = [r]
    else:
        results = []
        print(f"{'frames':>6} {'solver':>6} {'wall s':>8} {'CPU s':>8} {'ms/frame':>9} {'iters':>6} {'E final':>12} "
              f"{'E/E_adam':>9} {'postproc s':>10} {'peak Δ MB':>10} {'load':>5}", flush=True)
        for n in args.frames:
            adam_E = None
            for solver in args.solvers:
                if solver == "adam" and n > args.adam_max_frames:
                    continue
                cmd = [sys.executable, __file__, "--one", str(n), solver, "--iters", str(args.iters), "--threads",
                       str(args.threads), "--device", args.device] + (["--no-postproc"] if args.no_postproc else [])
                proc = subprocess.run(cmd, capture_output=True, text=True,
                                      env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
                if proc.returncode:
                    print(proc.stderr, file=sys.stderr)
                    return proc.returncode
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                E = r["energy_before_postproc"]
                if solver == "adam":
                    adam_E = E
                r["energy_ratio_to_adam"] = None if adam_E is None else E / adam_E
                results.append(r)
                ratio = "" if adam_E is None else f"{E / adam_E:.5f}"
                print(f"{n:>6} {solver:>6} {r['wall_s']:8.2f} {r['cpu_s']:8.2f} {r['ms_per_frame']:9.3f} "
                      f"{r['iters']:>6} "
                      f"{E:12.4f} {ratio:>9} {r['timings_s']['postproc_s']:10.2f} {r['peak_delta_mb']:10.1f} "
                      f"{r['load_avg_1min']:5.1f}", flush=True)
        print("E = energy of the optimised motion before post-processing (the quantity both solvers minimise); "
              "wall/CPU = the whole refine() call incl. post-processing", flush=True)
    if args.json:
        sys.path.insert(0, str(ROOT / "src"))
        from htd_refine.io.atomic import save_json

        save_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
