#!/usr/bin/env python3
"""Start-up time of the command line: ``htd-refine --help`` and ``htd-refine COMMAND --help``.

Each run is a fresh interpreter (``python -m htd_refine ...``), timed wall-clock; prints the median
and the worst of ``--repeats`` runs, and which heavy modules (torch, roma, numpy, scipy) the parser
imported. Target (issue 26): ``--help`` in at most 0.5 s. Usage:
python benchmarks/startup.py [--repeats 5] [--commands refine view]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _time(argv: list[str], repeats: int) -> list[float]:
    env = dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "htd_refine", *argv], env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.append(time.perf_counter() - t)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--commands", nargs="*", default=["refine", "batch", "view"])
    args = ap.parse_args(argv)
    sys.path.insert(0, str(SRC))
    probe = subprocess.run(
        [sys.executable, "-c", "import sys; from htd_refine.cli import build_parser; build_parser(); "
         "print(' '.join(m for m in ('torch', 'roma', 'numpy', 'scipy') if m in sys.modules) or 'none')"],
        env=dict(os.environ, PYTHONPATH=str(SRC)), capture_output=True, text=True, check=True)
    print(f"heavy modules imported by build_parser(): {probe.stdout.strip()}")
    bare = _time(["--version"], args.repeats)
    print(f"python -m htd_refine --version        median {statistics.median(bare):.3f} s  worst {max(bare):.3f} s")
    for argv_ in [["--help"]] + [[c, "--help"] for c in args.commands]:
        ts = _time(argv_, args.repeats)
        print(f"python -m htd_refine {' '.join(argv_):<18} median {statistics.median(ts):.3f} s  worst {max(ts):.3f} s")
    print(f"(load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
