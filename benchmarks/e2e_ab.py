"""Two source trees' `htd-refine refine` end to end and first run, alternately (issue 22: before / after).

    PYTHONPATH=src python benchmarks/e2e_ab.py --src OLD/src src [--frames 1000] [--repeats 3] [--first-run]
        [--threads 1 2] [--keep DIR]

Each repeat runs the 1,000-frame walk of ``benchmarks/long_refine.py`` (``write_inputs``: PVA-Net on the
keypoints, the LM solver, the contact post-processing, default options) through every tree in turn as a
subprocess ``python -m htd_refine refine IN -o OUT --threads 1 --quiet`` under ``/usr/bin/time``
(``long_refine.timed``: wall, CPU = user + system, peak RSS), the trees alternating so both see the same
load. ``--first-run``: each repeat copies each tree's ``htd_refine`` package to a fresh folder without
bytecode and times the first run there (it compiles and writes the bytecode, as the first run after a
``pip install`` that did not compile) and a second, warm one; with ``--pip`` the package is installed instead
(``pip install --no-deps --no-build-isolation --target``, from a copy of the tree's ``pyproject.toml``,
``README.md`` and ``src/``: pip compiles the bytecode at install, as a default ``pip install`` does).
``--threads 1 2 auto``: every tree with each thread count in turn (``--threads T`` of the CLI; two or more, or
auto on two cores, run the solver's two halves at once, ``optim/blocktri_split.py``; a tree before round 10
takes only numbers). ``--keep DIR``: each variant's
last output npz kept as ``DIR/<k>-<tree>-t<T>.npz``, and the largest difference of every float array against
the first variant's is printed. Prints every run and the medians per variant, with the 1-minute load; nothing
is asserted (figures of a shared machine).
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _pip_install(tree: Path, tmp: Path, target: Path) -> None:
    """``pip install`` of the tree (its parent holds pyproject.toml) into ``target``, bytecode compiled by pip."""
    import subprocess

    build = tmp / "build"
    shutil.rmtree(build, ignore_errors=True)
    shutil.copytree(tree, build / "src", ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(tree.parent / name, build / name)
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--quiet",
                    "--no-warn-script-location", "--target", str(target), str(build)], check=True)


def _one(tree: Path, src: Path, out: Path, first: bool, tmp: Path, pip: bool = False, threads: int = 1) -> list:
    from long_refine import refine_cmd, timed

    if not first:
        return [timed(refine_cmd(src, out, "auto", threads), {"PYTHONPATH": str(tree)})]
    fresh = tmp / "site"
    shutil.rmtree(fresh, ignore_errors=True)
    if pip:
        _pip_install(tree, tmp, fresh)
    else:
        shutil.copytree(tree / "htd_refine", fresh / "htd_refine",
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    env = {"PYTHONPATH": str(fresh), "PYTHONDONTWRITEBYTECODE": ""}
    return [timed(refine_cmd(src, out, "auto", threads), env) for _ in range(2)]


def _max_differences(paths: list) -> None:
    """The largest |difference| of every float array of each kept output against the first one's."""
    import numpy as np

    with np.load(paths[0]) as ref:
        base = {k: ref[k] for k in ref.files}
    for p in paths[1:]:
        with np.load(p) as z:
            worst = {k: float(np.abs(z[k].astype(np.float64) - base[k]).max()) for k in z.files
                     if k in base and z[k].dtype.kind == "f" and z[k].shape == base[k].shape and z[k].size}
        top = sorted(worst.items(), key=lambda kv: -kv[1])[:4]
        same = all(v == 0 for v in worst.values())
        print(f"{p.name} vs {paths[0].name}: " + ("identical float arrays" if same else
              "max |diff| " + ", ".join(f"{k} {v:.3g}" for k, v in top)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, nargs="+", required=True, help="source trees (folders holding htd_refine/)")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--first-run", action="store_true")
    ap.add_argument("--pip", action="store_true", help="--first-run after pip install (bytecode compiled by pip)")
    ap.add_argument("--threads", nargs="+", default=["1"],
                    help="thread counts to run each tree with (N or auto: the CLI's --threads)")
    ap.add_argument("--keep", type=Path, help="keep each variant's last output here and print their differences")
    a = ap.parse_args(argv)
    from long_refine import _machine, write_inputs

    trees = [p.resolve() for p in a.src]
    print(f"machine: {_machine()}; load {os.getloadavg()[0]:.1f}; {a.frames:,} frames, threads {a.threads}, "
          f"{('first run after pip install' if a.pip else 'first run') + ' + second' if a.first_run else 'warm'}",
          flush=True)
    variants = [(t, n) for t in trees for n in a.threads]
    name = {v: f"{v[0]}" + (f" --threads {v[1]}" if len(a.threads) > 1 else "") for v in variants}
    rows = {name[v]: [] for v in variants}
    kept = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src, _ = write_inputs(a.frames, tmp / "in")
        for rep in range(a.repeats):
            for k, (t, n) in enumerate(variants):
                rs = _one(t, src, tmp / "out.npz", a.first_run, tmp, a.pip, n)
                rows[name[(t, n)]].append(rs)
                if a.keep and rep == a.repeats - 1:
                    a.keep.mkdir(parents=True, exist_ok=True)
                    kept.append(a.keep / f"{k}-{t.parent.name or t.name}-t{n}.npz")
                    shutil.copy(tmp / "out.npz", kept[-1])
                print(f"{rep + 1}. {name[(t, n)]}: " + "; ".join(
                    f"{r['wall_s']} s wall, {r['cpu_s']} s CPU (system {r['sys_s']} s, {r['minor_faults']} minor "
                    f"faults), {r['peak_rss_mb']} MB" for r in rs)
                    + f"; load {rs[0]['load_before']} -> {rs[-1]['load_after']}", flush=True)
    for t, rs in rows.items():
        for k, label in enumerate(("first run", "second run") if a.first_run else ("run",)):
            w = statistics.median(r[k]["wall_s"] for r in rs)
            c = statistics.median(r[k]["cpu_s"] for r in rs)
            m = max(r[k]["peak_rss_mb"] for r in rs)
            print(f"{t} {label}: median {w:.2f} s wall, {c:.2f} s CPU (of {len(rs)}); peak RSS up to {m} MB")
    if len(kept) > 1:
        _max_differences(kept)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
