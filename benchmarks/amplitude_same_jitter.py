"""Amplitude kept by filters tuned to HTD-Refine's jitter (issue 21): what a filter strong enough to match the
refinement's smoothness keeps of the wrists' and ankles' peak speed and range of motion.

For each (init, scene, source) cell of a ``htd-refine bench --json`` result, the same clips and simulated
inits are rebuilt (same seed, same rules as the runner) and three filters on the world joints are swept:
Gaussian (σ frames), Savitzky–Golay (window, order 2), One-Euro (min cutoff Hz, β = 0). Per family the
setting whose pooled jitter is closest to the cell's HTD-Refine jitter is kept, and its peak speed / range
of motion kept (% of the GT's, :func:`htd_refine.metrics.feet.amplitude_kept`) is printed beside
HTD-Refine's (read from the JSON).

    python benchmarks/amplitude_same_jitter.py RESULT.json [--mocap DIR] [--markdown OUT]
"""
from __future__ import annotations

import argparse
import json
import sys
from types import SimpleNamespace

from scipy.ndimage import gaussian_filter1d

from htd_refine.bench.feet import feet_per_frame
from htd_refine.bench.filters import one_euro_joints, savgol_joints
from htd_refine.bench.runner import _fk, make_scene_for, prepare_clips, simulate_init
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.commands.bench import load_pools
from htd_refine.metrics import aggregate, jitter

GRIDS = {
    "gaussian": [0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0],
    "savgol": [5, 7, 9, 11, 15, 19, 25, 31],
    "one_euro": [0.3, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0],
}
TITLES = {"gaussian": "Gaussian σ", "savgol": "Savitzky–Golay window", "one_euro": "One-Euro min cutoff"}


def apply(name, j, fps, v):
    if name == "gaussian":
        return gaussian_filter1d(j, v, axis=0, mode="nearest")
    if name == "savgol":
        return savgol_joints(j, int(v), 2)
    return one_euro_joints(j, fps, float(v), 0.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result")
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--markdown")
    args = ap.parse_args()
    res = json.load(open(args.result))
    meta = res["_meta"]
    c = meta["config"]
    ns = SimpleNamespace(mocap=__import__("pathlib").Path(args.mocap), test_subsets="cmu_131_bvh,bandai_namco_1",
                         train_subsets="", cache=None, no_progress=True)
    test, _ = load_pools(ns, len(meta["clips"]), 0, c["min_frames"])
    test = prepare_clips(test, c["max_frames"], c["min_frames"])
    if [g.name for g in test] != [m["name"] for m in meta["clips"]]:
        print("the clips differ from the result's; pass the same --mocap", file=sys.stderr)
        return 2
    body = SkeletonBody(family=test[0].family)
    seed = meta["seed"]
    lines = ["| init | scene/source | method | setting | Jitter | Wrist speed (% GT) | Ankle speed (% GT) | Wrist ROM "
             "| Ankle ROM |",
             "|---|---|---|---|---:|---:|---:|---:|---:|"]
    for init in [k for k in res if not k.startswith("_")]:
        for key, block in res[init].items():
            scene, source = key.split("/")
            target = block["htd_refine"]["jitter"]
            inits = []
            for ci, gt in enumerate(test):
                scn = make_scene_for(gt, scene, seed, ci)
                seq = simulate_init(gt, scn, init, seed, ci, body, source)
                j, f = _fk(body, seq)
                inits.append((gt, j, f))
            h = block["htd_refine"]
            lines.append(f"| {init} | {key} | HTD-Refine | – | {h['jitter']:.1f} | {h['wrist_speed_kept']:.0f} | "
                         f"{h['ankle_speed_kept']:.0f} | {h['wrist_rom_kept']:.0f} | {h['ankle_rom_kept']:.0f} |")
            for name, grid in GRIDS.items():
                best = None
                for v in grid:
                    js = [apply(name, j, gt.fps, v) for gt, j, _ in inits]
                    jit = aggregate([jitter(x, gt.fps, per_frame=True) for x, (gt, _, _) in zip(js, inits)])
                    if best is None or abs(jit - target) < abs(best[1] - target):
                        best = (v, jit, js)
                v, jit, js = best
                per = [feet_per_frame(x, apply(name, f, gt.fps, v), gt) for x, (gt, _, f) in zip(js, inits)]
                k = {
                    m: aggregate([p[m] for p in per])
                    for m in ("wrist_speed_kept", "ankle_speed_kept", "wrist_rom_kept", "ankle_rom_kept")
                }
                lines.append(f"| {init} | {key} | {TITLES[name]} | {v:g} | {jit:.1f} | {k['wrist_speed_kept']:.0f} | "
                             f"{k['ankle_speed_kept']:.0f} | {k['wrist_rom_kept']:.0f} | {k['ankle_rom_kept']:.0f} |")
            print("\n".join(lines[-4:]), flush=True)
    if args.markdown:
        open(args.markdown, "w").write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
