"""Parallax rules side by side on the same no-ground tasks (issue 24, round 11; docs/results.md, "Body shape").

    PYTHONPATH=src python benchmarks/shape_parallax_screen.py --seeds 0,1,2 --scenes moving \
        --rules '{"default": {}, "min_stances 3": {"min_stances": 3}, "trim": {"trim": true}}' [--json OUT.json]

Each task is one of ``benchmarks/shape_table.py`` (its inputs exactly: the dev pool's first ``--max-clips`` clips,
statures x0.9 / x1.1, TRAM-/GVHMR-like inits, the scene's exact camera, SMPL-X coefficients the open body cannot
use), and the bone error is what the table's "exact, no ground, no height" row reports for it
(:func:`htd_refine.optim.shape.shape_for_input` with no ground and no height), with ``PARALLAX_RULE`` replaced by
``ParallaxRule(**kwargs)`` for each rule. Printed per rule: mean / worst task's mean bone error, the worst task, and
tasks worse / better than the first rule (by more than 0.1 points), with the largest moves. Bones only: no refine.

``--pieces``: instead, every triangulated piece of the first rule (posed with the 2D estimate, its first pass)
against the truth, per clip: the rms of its log factor over the init's true ankle depth error at its rows, its own
σ, and how far the true ankle moved over the piece (what the rays cannot tell from depth along the baseline).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def _tasks(seeds, scenes, max_clips):
    """(key, s_in, true betas) for every task, the inputs of shape_table.py's tasks (exact camera)."""
    import shape_estimate as se
    import shape_table as st
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_cues, make_scene_for, simulate_init
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools

    test, train = dev_pools(None, max_clips, 4, 240)
    body = SkeletonBody(family=test[0].family)
    out = []
    for seed in seeds:
        cfg = BenchConfig(scenes=list(scenes), inits=["tram", "gvhmr"], seed=seed, cues="sim", progress=False)
        with torch.no_grad():
            ranges = cue_ranges(train, cfg)
        for f in (0.9, 1.1):
            b_true = se.stature_betas(body, f)
            for ci, gt0 in enumerate(test):
                gt = se.reshape_gt(gt0, body, b_true)
                for kind in scenes:
                    scene = make_scene_for(gt, kind, seed, ci)
                    for init in ("tram", "gvhmr"):
                        iseq = simulate_init(gt, scene, init, seed, ci, body, source="exact")
                        cues = make_cues(gt, scene, iseq, cfg, ci, ranges)
                        s_in = iseq.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, betas=st.UNUSABLE)
                        out.append((f"seed {seed} x{f:g} {gt.name} {kind} {init}", s_in, b_true,
                                    (np.asarray(gt.coco17), np.asarray(scene.R_w2c), np.asarray(scene.t_w2c))))
    return body, out


def _pieces(body, tasks, rule) -> None:
    """Print the pieces of ``rule`` against the truth, per clip (``--pieces``)."""
    import torch

    from htd_refine.conventions import world_to_camera
    from htd_refine.optim.shape import estimate_shape
    from htd_refine.optim.shape_floor import ANKLES, _rows
    from htd_refine.optim.shape_parallax import parallax_depth_factor

    per: dict = {}
    for key, s_in, _, (gc, Rt, tt) in tasks:
        s = s_in.replace(betas=None)
        e = estimate_shape(s, body)
        b = None if e.betas is None else torch.as_tensor(e.betas)
        idx, det = np.arange(s.num_frames), []
        parallax_depth_factor(s, body, idx, betas=b, detail=det, **rule.rays())
        with torch.no_grad():
            ank = _rows(s, body, idx, b).coco17[:, list(ANKLES)].double().numpy()
        R, t = np.asarray(s.R_w2c, np.float64), np.asarray(s.t_w2c, np.float64)
        for d in det:
            r, j = d["rows"], ANKLES[d["side"]]
            zi = world_to_camera(ank[r, d["side"]], R[r], t[r])[:, 2]
            zt = world_to_camera(gc[r, j], Rt[r], tt[r])[:, 2]
            per.setdefault(key.split()[3], []).append((d["log_factor"] - np.log(np.median(zi / zt)),
                                                       float(np.ptp(gc[r, j], axis=0).max()), d["sigma"]))
    for clip, v in per.items():
        v = np.array(v)
        print(f"{clip}: {len(v)} pieces, rms {100 * np.sqrt(np.mean(v[:, 0] ** 2)):.1f} % off the init's true ankle "
              f"depth error (their sigma's median {100 * np.median(v[:, 2]):.1f} %), the true ankle moved "
              f"{100 * np.median(v[:, 1]):.1f} cm (median) over a piece")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--scenes", default="moving")
    ap.add_argument("--max-clips", type=int, default=2)
    ap.add_argument("--rules", default='{"default": {}}', help="JSON: name -> ParallaxRule keyword arguments")
    ap.add_argument("--pieces", action="store_true", help="the pieces against the truth (module docstring)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import shape_estimate as se

    from htd_refine.data import data_dir
    from htd_refine.optim import shape as sh
    from htd_refine.optim.shape_parallax import ParallaxRule

    if not (data_dir() / "mocap").is_dir():
        print(f"no motion capture under {data_dir() / 'mocap'} (set HTD_REFINE_DATA)", file=sys.stderr)
        return 2
    rules = {k: ParallaxRule(**v) for k, v in json.loads(a.rules).items()}
    t0 = time.perf_counter()
    body, tasks = _tasks([int(s) for s in a.seeds.split(",")], a.scenes.split(","), a.max_clips)
    if a.pieces:
        _pieces(body, tasks, next(iter(rules.values())))
        return 0
    errs = {}
    for name, rule in rules.items():
        sh.PARALLAX_RULE = rule
        e = []
        for _, s_in, b_true, _ in tasks:
            seq, _ = sh.shape_for_input(s_in, body)
            e.append(float(np.abs(se.bone_lengths(body, seq.betas) / se.bone_lengths(body, b_true) - 1).mean()))
        errs[name] = e
    keys = [k for k, *_ in tasks]
    base = np.array(errs[next(iter(rules))])
    for name, e in errs.items():
        e = np.array(e)
        d = e - base
        moves = "; ".join(f"{keys[i]} {100 * base[i]:.2f} -> {100 * e[i]:.2f}" for i in np.argsort(-np.abs(d))[:3]
                          if abs(d[i]) > 1e-3)
        print(f"{name}: mean / worst {100 * e.mean():.2f} / {100 * e.max():.2f} % ({keys[int(e.argmax())]}); worse / "
              f"better {int((d > 1e-3).sum())} / {int((d < -1e-3).sum())} of {len(e)} (max +{100 * d.max():.2f} / "
              f"{100 * d.min():.2f} points){'; ' + moves if moves else ''}")
    machine = {"loadavg": os.getloadavg(), "cpus": os.cpu_count(), "torch": torch.__version__, "threads": 1,
               "seconds": time.perf_counter() - t0}
    print(f"machine: {machine}")
    if a.json:
        from htd_refine.io.atomic import save_json

        save_json(a.json, {"keys": keys, "errors": errs, "rules": json.loads(a.rules), "machine": machine})
    return 0


if __name__ == "__main__":
    sys.exit(main())
