#!/usr/bin/env python
"""Size and speed of ``export --to glb|fbx|blend`` on a long motion (default 1,000 frames at 30 fps).

Prints: the GLB's size; the GLB writer's time in-process (median of --repeats) and ``htd-refine export``
end to end (process start included), wall and CPU; ``python -X importtime`` of that export (the slowest top-level
imports, and whether torch or scipy were imported: ``--to glb`` needs neither); with a bpy Python
(``--bpy-python``, default $HTD_REFINE_BPY_PYTHON)
and/or a Blender executable (``--blender``, default ``blender`` on PATH): their start-up alone
(``import bpy`` / ``blender -b --python-expr pass``) and the FBX / .blend export end to end, start-up included.
The targets of issue 20: GLB ≤ 5 MB and ≤ 5 s for 1,000 frames.

Run: ``OMP_NUM_THREADS=1 python benchmarks/export_speed.py [--frames 1000] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))


def walk(T: int, fps: float):
    from htd_refine.bench.retarget import synthetic_walk_params
    from htd_refine.sequence import MotionSequence

    go, bp, tr = synthetic_walk_params(T, fps, np.random.default_rng(0))
    t = np.arange(T) / fps
    C = np.stack((tr[:, 0] + 0.05 * np.sin(3 * t), np.full(T, 1.5), tr[:, 2] + 4.0), 1)
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    return MotionSequence(
        global_orient=go,
        body_pose=bp,
        transl=tr,
        R_w2c=R,
        t_w2c=-np.einsum("tij,tj->ti", R, C),
        K=np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]),
        fps=fps,
        family="smplx",
        image_size=(1280, 720),
    )


def timed(cmd, env=None) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"failed: {' '.join(map(str, cmd))}\n{r.stderr[-1500:]}")
    return dt


def timed_cpu(cmd, env=None) -> tuple[float, float]:
    """(wall s, CPU s of the child) of a command."""
    before = os.times()
    wall = timed(cmd, env)
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def import_profile(cmd, env) -> tuple[float, list, bool, bool]:
    """``-X importtime`` of ``cmd`` (a ``python -m ...`` list): (total s of top-level imports, the 5 slowest
    [(module, s)], torch imported, scipy imported)."""
    r = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True, env=env)
    top, names = [], set()
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, name = line.split("|")
        if cum.strip().isdigit():
            names.add(name.strip().split(".")[0])
            if not name.startswith("  "):  # a top-level import (nested ones are indented)
                top.append((name.strip(), int(cum) / 1e6))
    return sum(t for _, t in top), sorted(top, key=lambda x: -x[1])[:5], "torch" in names, "scipy" in names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bpy-python", default=os.environ.get("HTD_REFINE_BPY_PYTHON"))
    ap.add_argument("--blender", default=shutil.which("blender"))
    args = ap.parse_args(argv)

    from htd_refine.io.npz import save_sequence_npz
    from htd_refine.io.writers.blender import _env
    from htd_refine.io.writers.gltf import export_glb

    seq = walk(args.frames, args.fps)
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        npz = td / "motion.npz"
        save_sequence_npz(npz, seq)
        glb = td / "m.glb"
        export_glb(glb, seq)  # warm (asset load, imports)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            export_glb(glb, seq)
            times.append(time.perf_counter() - t0)
        size = glb.stat().st_size
        env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
        cli = [sys.executable, "-m", "htd_refine", "export", str(npz), "-o", str(td / "cli.glb"), "--force"]
        runs = [timed_cpu(cli, env) for _ in range(args.repeats)]
        e2e, e2e_cpu = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
        base = statistics.median(
            timed([sys.executable, "-m", "htd_refine", "inspect", str(npz)], env) for _ in range(args.repeats)
        )
        imp, slowest, torch_in, scipy_in = import_profile(cli, env)
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(
            f"{args.frames} frames at {args.fps:g} fps, one person, open body; load average {load:.1f} on "
            f"{os.cpu_count()} CPUs"
        )
        print(
            f"GLB: {size / 1e6:.2f} MB; writer in-process {statistics.median(times):.3f} s (median of {args.repeats}); "
            f"`htd-refine export --to glb` end to end {e2e:.2f} s wall, {e2e_cpu:.2f} s CPU (median of {args.repeats}; "
            f"`htd-refine inspect` of the same npz, which imports torch: {base:.2f} s)"
        )
        print(
            f"-X importtime of that export: top-level imports {imp:.2f} s; slowest "
            + ", ".join(f"{n} {t:.2f} s" for n, t in slowest)
            + f"; torch imported: {'yes' if torch_in else 'no'}; scipy imported: {'yes' if scipy_in else 'no'}"
        )
        if args.bpy_python:
            start = timed([args.bpy_python, "-c", "import bpy"])
            for to in ("fbx", "blend"):
                dt = timed(
                    [
                        sys.executable,
                        "-m",
                        "htd_refine",
                        "export",
                        str(npz),
                        "--to",
                        to,
                        "-o",
                        str(td / f"m.{to}"),
                        "--blender",
                        args.bpy_python,
                        "--force",
                    ],
                    env,
                )
                print(
                    f"{to.upper()} via bpy ({args.bpy_python}): end to end {dt:.2f} s, of which `import bpy` alone "
                    f"{start:.2f} s; file {(td / f'm.{to}').stat().st_size / 1e6:.2f} MB"
                )
        if args.blender:
            start = timed([args.blender, "-b", "--factory-startup", "--python-expr", "pass"], _env("exe"))
            for to in ("fbx", "blend"):
                dt = timed(
                    [
                        sys.executable,
                        "-m",
                        "htd_refine",
                        "export",
                        str(npz),
                        "--to",
                        to,
                        "-o",
                        str(td / f"b.{to}"),
                        "--blender",
                        args.blender,
                        "--force",
                    ],
                    env,
                )
                print(
                    f"{to.upper()} via {args.blender}: end to end {dt:.2f} s, of which Blender's start-up alone "
                    f"{start:.2f} s; file {(td / f'b.{to}').stat().st_size / 1e6:.2f} MB"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
