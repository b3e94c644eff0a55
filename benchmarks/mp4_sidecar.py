#!/usr/bin/env python3
"""``inspect`` of a GVHMR input beside a 2 GB video (issue 26, item 9): wall time and peak memory.

The GVHMR reader reads the image size from the ``.mp4`` beside its input (``io.probe.mp4_size``).
This makes, in a temporary folder, a small ``hmr4d_results.pt`` and a sparse ``0_input_video.mp4``
of ``--gb`` GB (ftyp, a huge ``mdat`` that uses no disk, then ``moov``), runs
``python -m htd_refine inspect`` on it as a fresh process, and prints its wall time and peak RSS
(``getrusage`` of the child), next to the same command without the sidecar (the interpreter and
torch alone). Then it times ``mp4_size`` on files of nothing but ``tkhd`` boxes (8 and 16 MB: 27.7 s
and 112 s before the fix). Targets: ≤ 1 s and ≤ 400 MB more than without the sidecar.
Usage: python benchmarks/mp4_sidecar.py [--gb 2]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tests.helpers
sys.path.insert(0, str(ROOT / "src"))


def _child(argv) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one fresh ``python -m htd_refine`` process."""
    code = ("import resource, subprocess, sys, time\n"
            "t = time.perf_counter()\n"
            "r = subprocess.run([sys.executable, '-m', 'htd_refine', *sys.argv[1:]], stdout=subprocess.DEVNULL)\n"
            "w = time.perf_counter() - t\n"
            "print(r.returncode, w, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code, *map(str, argv)], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    if out[0] != "0":
        raise SystemExit(f"inspect failed with exit code {out[0]}")
    return float(out[1]), float(out[2])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gb", type=float, default=2.0)
    args = ap.parse_args(argv)
    from htd_refine.io.probe import mp4_size
    from tests.helpers.bad_inputs import write_gvhmr
    from tests.helpers.mp4 import _box, _tkhd, sparse_mp4

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        bare = write_gvhmr(d / "bare")
        g = write_gvhmr(d / "g")
        v = sparse_mp4(g.parent / "0_input_video.mp4", gap=int(args.gb * (1 << 30)))
        w0, m0 = _child(["inspect", bare])
        w1, m1 = _child(["inspect", g])
        print(f"inspect, no sidecar:                 {w0:.2f} s wall, peak RSS {m0:.0f} MB")
        print(f"inspect, {v.stat().st_size / 2**30:.1f} GB sparse mp4 beside it: {w1:.2f} s wall, peak RSS {m1:.0f} MB "
              f"(+{w1 - w0:.2f} s, +{m1 - m0:.0f} MB)")
        t = time.perf_counter()
        size = mp4_size(v)
        print(f"mp4_size of the {args.gb:g} GB file alone: {size} in {1e3 * (time.perf_counter() - t):.2f} ms")
        for mb in (8, 16):
            p = d / f"tkhd{mb}.mp4"
            box = _box(b"trak", _tkhd(0, 0))
            p.write_bytes(_box(b"moov", box * (mb * 2**20 // len(box))))
            t = time.perf_counter()
            r = mp4_size(p)
            print(f"mp4_size of {mb} MB of tkhd boxes: {r} in {1e3 * (time.perf_counter() - t):.2f} ms")
    print(f"(load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
