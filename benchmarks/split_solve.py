"""The CPU block-tridiagonal factor and solve, serial vs from both ends in two threads (issue 22: the second core).

    PYTHONPATH=src python benchmarks/split_solve.py [--frames 1000] [--n 75] [--repeats 5]

A random positive definite block band the size of the 1,000-frame walk's Gauss–Newton system (T frames × n
parameters, float32, ``JᵀJ`` of residuals over 4 consecutive frames plus a diagonal), factored and solved by
``CPUBlockTri`` with one half (the serial factor) and two (``optim/blocktri_split.py``), alternately. Prints each
run's wall and process CPU for one factorisation and one solve, the medians, the CPU time of each of the two
threads inside the split (``time.thread_time``: what load distorts least) and the largest relative difference
between the two solutions. Nothing is asserted (figures of a shared machine).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def random_band(T: int, n: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    Hb = np.zeros((T, 4, n, n), np.float32)
    for t in range(T - 3):
        J = rng.standard_normal((n // 2, 4 * n)).astype(np.float32) * 0.3
        blk = J.T @ J
        for i in range(4):
            for d in range(4 - i):
                Hb[t + i, d] += blk[i * n:(i + 1) * n, (i + d) * n:(i + d + 1) * n]
    Hb[:, 0] += np.eye(n, dtype=np.float32)
    return Hb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--n", type=int, default=75)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    import numpy as np

    from htd_refine.optim import blocktri_split
    from htd_refine.optim.blocktri_cpu import CPUBlockTri

    thread_cpu: list = []
    real = blocktri_split.in_two

    def timed_in_two(top, bottom):  # each half's own thread CPU
        def t_top():
            c = time.thread_time()
            v = top()
            thread_cpu.append(("top", time.thread_time() - c))
            return v

        def t_bottom():
            c = time.thread_time()
            v = bottom()
            thread_cpu.append(("bottom", time.thread_time() - c))
            return v

        return real(t_top, t_bottom)

    blocktri_split.in_two = timed_in_two
    Hb = random_band(a.frames, a.n)
    rhs = np.random.default_rng(1).standard_normal((a.frames, a.n)).astype(np.float32)
    print(f"{a.frames} frames x {a.n}, float32, load {os.getloadavg()[0]:.1f}, cores {os.cpu_count()}", flush=True)
    res = {1: [], 2: []}
    sols = {}
    for rep in range(a.repeats):
        for h in (1, 2):
            blocktri_split.set_halves(h)
            f = CPUBlockTri(Hb)
            thread_cpu.clear()
            w, c = time.perf_counter(), time.process_time()
            f.factor(1e-3)
            fw, fc = time.perf_counter() - w, time.process_time() - c
            fth = list(thread_cpu)
            thread_cpu.clear()
            w, c = time.perf_counter(), time.process_time()
            sols[h] = f.solve(rhs)
            sw, sc = time.perf_counter() - w, time.process_time() - c
            sth = list(thread_cpu)
            res[h].append((fw, fc, sw, sc))
            halves = "" if h == 1 else "; threads' CPU: factor " + ", ".join(
                f"{k} {v * 1e3:.0f}" for k, v in fth) + " ms, solve " + ", ".join(
                f"{k} {v * 1e3:.1f}" for k, v in sth) + " ms (forward + back)"
            print(f"{rep + 1}. halves {h}: factor {fw * 1e3:.0f} ms wall / {fc * 1e3:.0f} ms CPU, solve "
                  f"{sw * 1e3:.1f} / {sc * 1e3:.1f} ms{halves}; load {os.getloadavg()[0]:.1f}", flush=True)
    for h, rs in res.items():
        med = [statistics.median(r[i] for r in rs) * 1e3 for i in range(4)]
        print(f"halves {h}: median factor {med[0]:.0f} ms wall / {med[1]:.0f} ms CPU, solve {med[2]:.1f} / "
              f"{med[3]:.1f} ms (of {len(rs)})")
    d = np.abs(sols[2] - sols[1]).max() / np.abs(sols[1]).max()
    print(f"largest |split - serial| / max |serial|: {d:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
