"""Wall time and peak memory of the full HTD-Refine optimisation on the open skeleton body.

    PYTHONPATH=src python benchmarks/refine_speed.py --frames 300 1000 3000 --threads 2

Each size runs in a fresh subprocess so that its peak RSS (``ru_maxrss``) is its own; the
reported memory is that peak minus the RSS after imports and building the inputs (the
optimiser's own footprint). Inputs: the synthetic walk of tests/test_optim_refine.py with
HMR-like per-frame jitter, exact cues from the clean motion, 1,500 iterations (paper), and the
default post-processing (200 IK iterations) unless --no-postproc.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    # ru_maxrss is KiB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def current_rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        import os

        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return float("nan")


def run_one(frames: int, iters: int, threads: int, postproc: bool, device: str) -> dict:
    import torch

    sys.path.insert(0, str(ROOT / "tests"))
    from test_optim_refine import exact_cues, make_walk  # the synthetic walk used by the tests

    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.optim import RefineConfig, refine

    torch.set_num_threads(threads)
    body = SkeletonBody("smpl").to(device)
    clean = make_walk(frames)
    noisy = make_walk(frames, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body.cpu(), clean)
    body = body.to(device)
    base_rss = current_rss_mb()
    base_peak = rss_mb()
    t0 = time.perf_counter()
    res = refine(noisy, body, cues, RefineConfig(iters=iters, postproc=postproc, progress=False, device=device))
    wall = time.perf_counter() - t0
    out = {
        "frames": frames, "iters": iters, "threads": threads, "device": device, "postproc": postproc,
        "wall_s": round(wall, 2), "ms_per_iter": round(1000 * res.timings_s["optim_s"] / max(iters, 1), 2),
        "timings_s": {k: round(v, 2) for k, v in res.timings_s.items()},
        "peak_rss_mb": round(rss_mb(), 1), "rss_before_mb": round(base_rss, 1),
        "peak_delta_mb": round(rss_mb() - max(base_rss, 0), 1),
        "peak_before_mb": round(base_peak, 1),
    }
    if device.startswith("cuda"):
        out["cuda_peak_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, nargs="+", default=[300, 1000, 3000])
    p.add_argument("--iters", type=int, default=1500)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-postproc", action="store_true")
    p.add_argument("--json", metavar="PATH", help="also write the results here")
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: run one size in this process
    args = p.parse_args(argv)
    if args.one is not None:
        print(json.dumps(run_one(args.one, args.iters, args.threads, not args.no_postproc, args.device)))
        return 0
    results = []
    for n in args.frames:
        cmd = [sys.executable, __file__, "--one", str(n), "--iters", str(args.iters), "--threads", str(args.threads),
               "--device", args.device] + (["--no-postproc"] if args.no_postproc else [])
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**__import__("os").environ,
                              "PYTHONPATH": str(ROOT / "src")})
        if proc.returncode:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        results.append(r)
        print(f"{r['frames']:>5} frames x {r['iters']} it, {r['threads']} threads, {r['device']}: {r['wall_s']:7.1f} s "
              f"({r['ms_per_iter']} ms/it; scale {r['timings_s']['scale_s']} s, optim {r['timings_s']['optim_s']} s, "
              f"postproc {r['timings_s']['postproc_s']} s), peak RSS {r['peak_rss_mb']} MB "
              f"(+{r['peak_delta_mb']} MB over the inputs)", flush=True)
    if args.json:
        sys.path.insert(0, str(ROOT / "src"))
        from htd_refine.io.atomic import save_json

        save_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
