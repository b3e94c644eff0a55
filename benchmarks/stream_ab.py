"""Streaming cost of two (or more) source trees, measured alternately on the same machine (issue 22).

    PYTHONPATH=src python benchmarks/stream_ab.py --src /tmp/main/src src --repeats 3
    PYTHONPATH=src python benchmarks/stream_ab.py --src /tmp/main/src src --pva --hop 0 24
    PYTHONPATH=src python benchmarks/stream_ab.py --src /tmp/main/src src \
        --input ../shared/data/hmr_outputs/gvhmr_demo1/hmr4d_results.pt

On a shared machine one timing says little (CPU time grows with the load too); here every repeat runs each
tree once, one after the other, in a fresh process (``PYTHONPATH`` = that tree), so the trees meet the same
load. A run streams the dev pool's first test clip (``htd-refine bench``'s pool, ``--max-frames`` frames)
through :func:`htd_refine.optim.stream_replay.replay` four times (static and moving camera, TRAM- and
GVHMR-like inits; simulated cues, or ``--pva``: PVA-Net on every window from the simulated keypoints),
latency 1 s, one thread, after one warm-up replay, and prints the CPU time of the replays (this thread, the
whole ``push``/``flush`` path) per streamed frame. Medians over ``--repeats``; ``--hop`` values (0 = the
tree's default) multiply the variants. ``--input FILE`` streams a real HMR output instead: ``refine --stream``'s
own path (:func:`htd_refine.pipeline.refine_file`: its reader, shape, PVA-Net per window, default options) run
twice in the process; printed is the report's ``solver.compute_ms_per_frame_cpu`` of the first run (what
``htd-refine refine --stream --report`` says: the first window's lazy imports and PVA-Net load included) and
of the second; with ``--save DIR`` each tree's first output is kept (``DIR/<n>.npz``); ``--windows`` prints each
solve's CPU, frames and LM steps. Make the other tree
with e.g. ``git archive MAIN src | tar -x -C /tmp/main``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

CHILD = r"""
import sys, time
import torch
torch.set_num_threads(1)
from htd_refine.bench.runner import BenchConfig, cue_ranges, make_cues, make_scene_for, simulate_init
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.commands.bench import dev_pools
from htd_refine.data import data_dir
from htd_refine.optim import RefineConfig, SolverConfig
from htd_refine.optim.stream_replay import replay
hop, pva, frames = int(sys.argv[1]) or None, sys.argv[2] == "1", int(sys.argv[3])
test, train = dev_pools(data_dir() / "mocap", 1, 4, frames)
cfg = BenchConfig(scenes=["static", "moving"], inits=["tram", "gvhmr"], seed=0, cues="sim", progress=False)
body = SkeletonBody(family=test[0].family)
with torch.no_grad():
    ranges = cue_ranges(train, cfg)
gt, tasks = test[0], []
for kind in ("static", "moving"):
    scene = make_scene_for(gt, kind, 0, 0)
    for init in ("tram", "gvhmr"):
        s = simulate_init(gt, scene, init, 0, 0, body, source="roots")
        c = make_cues(gt, scene, s, cfg, 0, ranges)
        tasks.append((s.replace(kp2d=c.kp2d, kp2d_conf=c.kp2d_conf), "pva") if pva else (s, c))
scfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
replay(tasks[0][0], body, tasks[0][1], scfg, 1.0, hop=hop)  # warm-up: lazy imports, first calls
t, n = time.thread_time(), 0
for s, c in tasks:
    replay(s, body, c, scfg, 1.0, hop=hop)
    n += s.num_frames
print(f"{1e3 * (time.thread_time() - t) / n:.3f}")
"""

CHILD_INPUT = r"""
import json, sys
import torch
torch.set_num_threads(1)
from htd_refine.pipeline import RefineJob, refine_file
from htd_refine.pipeline.options import options_from_cli
import htd_refine.optim.streaming as streaming
made, init = [], streaming.StreamingRefiner.__init__
def keep(self, *a, **k):  # the run's refiner, for its per-window stats
    init(self, *a, **k)
    made.append(self)
streaming.StreamingRefiner.__init__ = keep
inp, save = sys.argv[1], sys.argv[2]
opts = options_from_cli({"stream": True, "threads": 1, "quiet": True})
ms = []
for r in range(2):
    res = refine_file(RefineJob(input=inp, output=(save or None) if r == 0 else None, options=opts))
    ms.append(res.people[0].refine.solver["compute_ms_per_frame_cpu"])
    st = made[-1].stats
    print(f"windows run {r + 1}: CPU ms {[round(1e3 * c) for c in st.solve_cpu_s]}, frames {st.window_frames}, "
          f"LM steps {st.lm_steps}")
print(f"{ms[0]:.3f} {ms[1]:.3f}")
"""


def _input_runs(a) -> int:
    runs: dict = {}
    for r in range(a.repeats):
        for n, src in enumerate(a.src):
            env = {**os.environ, "PYTHONPATH": os.path.abspath(src), "OMP_NUM_THREADS": "1"}
            save = os.path.join(a.save, f"{n}.npz") if a.save and r == 0 else ""
            out = subprocess.run([sys.executable, "-c", CHILD_INPUT, a.input, save], env=env, capture_output=True,
                                 text=True)
            if out.returncode:
                print(out.stderr[-2000:], file=sys.stderr)
                return 1
            first, second = (float(x) for x in out.stdout.split()[-2:])
            runs.setdefault(src, []).append((first, second))
            if a.windows:
                print("\n".join(f"  {src}: {line}" for line in out.stdout.splitlines() if line.startswith("windows")))
            print(f"repeat {r + 1}: {src}: {first:.2f} ms/frame CPU first run, {second:.2f} second "
                  f"(load {os.getloadavg()[0]:.1f})", flush=True)
    print(f"refine --stream {a.input} (the report's solver.compute_ms_per_frame_cpu), latency 1 s, one thread, "
          f"{os.cpu_count()}-core CPU; median of {a.repeats}:")
    for src, v in runs.items():
        print(f"  {src}: first run {statistics.median(x for x, _ in v):.2f} ms/frame CPU "
              f"{[round(x, 2) for x, _ in v]}, second {statistics.median(y for _, y in v):.2f} "
              f"{[round(y, 2) for _, y in v]}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--src", nargs="+", required=True, help="source trees (folders holding htd_refine/)")
    ap.add_argument("--hop", type=int, nargs="+", default=[0])
    ap.add_argument("--pva", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--input", help="a real HMR output streamed through refine_file (see above)")
    ap.add_argument("--save", help="with --input: keep each tree's first output in this folder")
    ap.add_argument("--windows", action="store_true",
                    help="with --input: each solve's CPU (ms), frames and LM steps, both runs of every repeat")
    a = ap.parse_args(argv)
    if a.input:
        if a.save:
            os.makedirs(a.save, exist_ok=True)
        return _input_runs(a)
    runs: dict = {}
    for r in range(a.repeats):
        for src in a.src:
            for hop in a.hop:
                env = {**os.environ, "PYTHONPATH": os.path.abspath(src), "OMP_NUM_THREADS": "1"}
                out = subprocess.run([sys.executable, "-c", CHILD, str(hop), "1" if a.pva else "0", str(a.max_frames)],
                                     env=env, capture_output=True, text=True)
                if out.returncode:
                    print(out.stderr[-2000:], file=sys.stderr)
                    return 1
                ms = float(out.stdout.split()[-1])
                runs.setdefault((src, hop), []).append(ms)
                print(f"repeat {r + 1}: {src} hop {hop or 'default'}: {ms:.2f} ms/frame CPU "
                      f"(load {os.getloadavg()[0]:.1f})", flush=True)
    print(f"streaming cost, {'PVA-Net per window' if a.pva else 'simulated cues'}, latency 1 s, one thread, "
          f"{os.cpu_count()}-core CPU; median of {a.repeats}:")
    for (src, hop), v in runs.items():
        print(f"  {src} hop {hop or 'default'}: {statistics.median(v):.2f} ms/frame CPU  {[round(x, 2) for x in v]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
