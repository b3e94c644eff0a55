"""Speed of the LM solver's block-tridiagonal factorisation: the torch loop vs SciPy BLAS/LAPACK (issue 22).

    PYTHONPATH=src python benchmarks/factor_speed.py --frames 1000 --n 75 --repeats 3

A positive definite block band like the solver's (``H = JᵀJ + I`` of residuals over 4 consecutive frames,
n = 75 parameters per frame, float32 as ``LMSettings.matrix_dtype``), factored with μ = 1e-3 and solved
for one right-hand side by :class:`htd_refine.optim.banded.BlockTriFactor` through its torch loop
(``backend="torch"``, what every device ran before) and through :mod:`htd_refine.optim.blocktri_cpu` (what
the CPU runs now), alternately in one process, one thread; the minimum over ``--repeats``. Prints both,
their ratio and the relative difference of the two solutions (float noise) against the float64 solve.

``--blocks`` also times the three routines of one super-block (225×225 float32, one thread): SciPy's
``spotrf``/``strsm``/``ssyrk`` against ``torch.linalg.cholesky``/``solve_triangular``/``matmul``, which release
the GIL (what a two-thread factorisation in torch would run; issue 22 round 6).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def band(T: int, n: int, seed: int = 0):
    import torch

    g = torch.Generator().manual_seed(seed)
    J = torch.randn(T - 3, 6, 4 * n, dtype=torch.float64, generator=g)  # 6 residuals per 4-frame window
    blk = J.transpose(1, 2) @ J  # (T-3, 4n, 4n)
    Hb = torch.zeros(T, 4, n, n, dtype=torch.float64)
    for i in range(4):
        for d in range(4 - i):
            Hb[i:T - 3 + i, d] += blk[:, i * n:(i + 1) * n, (i + d) * n:(i + d + 1) * n]
    Hb[:, 0] += torch.eye(n, dtype=torch.float64)
    return Hb


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--n", type=int, default=75)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--blocks", action="store_true", help="also time one super-block's routines, SciPy vs torch")
    a = p.parse_args(argv)
    import torch

    from htd_refine.optim.banded import BlockTriFactor

    torch.set_num_threads(1)
    Hb64 = band(a.frames, a.n)
    rhs = torch.randn(a.frames, a.n, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    ref = BlockTriFactor(Hb64)
    ref.factor(1e-3)
    x64 = ref.solve(rhs)
    Hb = Hb64.float()
    best = {"torch": 1e9, "scipy": 1e9}
    sol = {}
    for _ in range(a.repeats):
        for kind in ("torch", "scipy"):
            t0 = time.process_time()
            f = BlockTriFactor(Hb, backend="torch" if kind == "torch" else "cpu")
            f.factor(1e-3)
            x = f.solve(rhs.float())
            best[kind] = min(best[kind], time.process_time() - t0)
            sol[kind] = x.double()
    err = {k: float((v - x64).norm() / x64.norm()) for k, v in sol.items()}
    print(f"$ python benchmarks/factor_speed.py --frames {a.frames} --n {a.n} --repeats {a.repeats}")
    print(f"machine: {os.cpu_count()}-core {platform.machine()} CPU, torch {torch.__version__}, 1 thread, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"set-up + factor + one solve, {a.frames} frames x {a.n}, float32 (CPU s, min of {a.repeats}): torch loop "
          f"{best['torch']:.3f} s, scipy {best['scipy']:.3f} s ({best['torch'] / best['scipy']:.2f}x)")
    print(f"relative error vs the float64 solve: torch {err['torch']:.2e}, scipy {err['scipy']:.2e}")
    if a.blocks:
        blocks(3 * a.n)
    return 0


def blocks(b: int, calls: int = 200) -> None:
    """CPU ms per call of one super-block's factorisation routines, SciPy (OpenBLAS) vs torch, one thread."""
    import numpy as np
    import torch

    from htd_refine.core.lapack import blas_threads, routines

    blas, lapack = routines()
    rng = np.random.default_rng(0)
    A = rng.standard_normal((b, b)).astype(np.float32)
    S = np.asfortranarray(A @ A.T + b * np.eye(b, dtype=np.float32))
    U = np.asfortranarray(rng.standard_normal((b, b)).astype(np.float32))
    St, Ut = torch.from_numpy(np.ascontiguousarray(S)), torch.from_numpy(np.ascontiguousarray(U))

    def ms(f) -> float:
        f()
        t = time.process_time()
        for _ in range(calls):
            f()
        return 1e3 * (time.process_time() - t) / calls

    with blas_threads(1):
        L, _ = lapack.spotrf(S.copy(order="F"), lower=1, clean=1)
        Lt = torch.linalg.cholesky(St)
        rows = [("cholesky", lambda: lapack.spotrf(S, lower=1, clean=1), lambda: torch.linalg.cholesky(St)),
                ("triangular solve (b columns)", lambda: blas.strsm(1.0, L, U, lower=1),
                 lambda: torch.linalg.solve_triangular(Lt, Ut, upper=False)),
                ("UᵀU (syrk / matmul)", lambda: blas.ssyrk(1.0, U, trans=1, lower=1), lambda: Ut.T @ Ut)]
        for label, f_scipy, f_torch in rows:
            a, t = ms(f_scipy), ms(f_torch)
            print(f"{b}x{b} float32 {label}: SciPy {a:.3f} ms, torch {t:.3f} ms ({t / a:.2f}x); "
                  f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    raise SystemExit(main())
