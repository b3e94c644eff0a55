"""Does the solve's own energy tell a true layout scale from a false one? (issue 25, stress scenarios)

    PYTHONPATH=src python benchmarks/scale_candidates.py --seed 0 --json /tmp/cand0.json

For every task of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5
--slam-scales 0.5,2``, 6 clips × static/moving × roots/exact/slam × TRAM-/GVHMR-/Human3R-like) where the
scale calibration applies a scale s ≠ 1, the refinement with s and without it (``ScaleConfig(calibration
=False)``), both with the post-solve check off (``energy_check=False``). Printed per task: the scale that
would be right (1 / the simulated layout scale), s, WA-MPJPE (mm) of the init and of both solves, and
what the input can judge of both: the energy before post-processing, the velocity-cue residual (m/s) and
the reprojection (px). The summary counts how often the lower energy picked the lower WA-MPJPE and what
:mod:`htd_refine.optim.scale_check`'s rule (keep s when its energy is below 0.9 × the unscaled one's) does
to the clips over WA ×1.10.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace

#: the stress benchmark's tasks (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``)
STRESS = dict(scenes=["static", "moving"], inits=["tram", "gvhmr", "human3r"], cues="sim", progress=False,
              max_frames=45, offset_m=(0.3, 1.5), slam_scales=(0.5, 2.0))
STRESS_SOURCES = ("roots", "exact", "slam")


def stress_pools(max_clips: int = 6):
    """(test, train) dev pools of 45-frame clips, or None (and a message) without motion capture."""
    from htd_refine.commands.bench import dev_pools
    from htd_refine.data import data_dir

    if not (data_dir() / "mocap").is_dir():
        print(f"no motion capture under {data_dir() / 'mocap'} (set HTD_REFINE_DATA)", file=sys.stderr)
        return None
    return dev_pools(None, max_clips, 3, 45)


def stress_cases(seed: int, pools, want=None):
    """(clip index, gt, scene kind, scene, camera source, init, seq, cues, body) of every stress task of one seed,
    in the benchmark's order (clip, scene, source, init); ``want``: only these (clip, scene, source, init)."""
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges
    from htd_refine.bench.task import make_cues, make_scene_for, simulate_init
    from htd_refine.body.skeleton import SkeletonBody

    test, train = pools
    cfg = BenchConfig(seed=seed, **STRESS)
    body = SkeletonBody(family=test[0].family)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg)
    for ci, gt in enumerate(test):
        for kind in cfg.scenes:
            scene = make_scene_for(gt, kind, seed, ci)
            for source in STRESS_SOURCES:
                for init in cfg.inits:
                    if want is not None and (gt.name, kind, source, init) not in want:
                        continue
                    seq = simulate_init(gt, scene, init, seed, ci, body, source, cfg.offset_m, cfg.slam_scales)
                    yield ci, gt, kind, scene, source, init, seq, make_cues(gt, scene, seq, cfg, ci, ranges), body


def stress_rows(seed: int, make_row, line):
    """One row per stress task of ``seed``, ``make_row(case, cfg)`` on each of :func:`stress_cases`'s tuples with
    the documented stress configuration and torch on one thread, each printed by ``line`` as it is made; None (and a
    message) without motion capture."""
    import torch

    torch.set_num_threads(1)
    pools = stress_pools()
    if pools is None:
        return None
    cfg = stress_config()
    rows = []
    for case in stress_cases(seed, pools):
        rows.append(make_row(case, cfg))
        print(line(rows[-1]), flush=True)
    return rows


def stress_with_records(seed: int, src: str, pools):
    """Each stress case of ``seed`` (:func:`stress_cases`'s tuple) with its per-clip record in the bench JSON
    ``src`` of the same seed, as ``(case, record)``; cases ``src`` lacks are skipped. Torch runs one thread."""
    import torch

    from htd_refine.bench.worst import per_clip_by_task

    torch.set_num_threads(1)
    with open(src) as f:
        pcs = per_clip_by_task(json.load(f))
    for case in stress_cases(seed, pools):
        _, gt, kind, _scene, source, init = case[:6]
        pc = pcs.get((gt.name, kind, source, init))
        if pc is not None:
            yield case, pc


def stress_config():
    """The refine configuration of the documented stress command: the bench's htd_refine method, 1,500 LM iterations."""
    from htd_refine.bench.methods import METHOD, refine_config

    return refine_config(METHOD["htd_refine"], 1500, "lm")


def presolve(seq, body, cues, cfg):
    """What refine decides before its solve (the scale, the robust start: optim.preprocess's state), called as
    :func:`htd_refine.optim.refine.refine` calls it."""
    import time

    from htd_refine.optim.preprocess import preprocess
    from htd_refine.optim.refine import _betas

    return preprocess(seq, body, _betas(body, seq, body.device, body.dtype), cues, cfg, body.device, body.dtype,
                      time.perf_counter())


def wa_rte(body, seq, g, fps) -> tuple[float, float]:
    """(WA-MPJPE mm, RTE %) of ``seq`` against the truth ``g`` (bench.task._gt_dict), as the bench aggregates them."""
    from htd_refine.bench.methods import fk, pred_dict
    from htd_refine.metrics import aggregate, evaluate_motion

    ev = evaluate_motion(pred_dict(*fk(body, seq), seq), g, fps=fps)
    return float(aggregate([ev.per_frame["wa_mpjpe"]])), float(aggregate([ev.per_frame["rte"]]))


def finish(rows, json_path) -> int:
    """The machine line, and ``rows`` written to ``json_path`` (when given): the end of every stress diagnosis."""
    import torch

    print(f"machine: loadavg {os.getloadavg()}, {os.cpu_count()} CPUs, torch {torch.__version__}, 1 thread")
    if json_path:
        with open(json_path, "w") as f:
            json.dump(rows, f)
    return 0


def _run(refine, seq, body, cues, cfg, g, fps, fk, pred_dict, evaluate_motion, aggregate):
    res = refine(seq, body, cues, cfg)
    ev = evaluate_motion(pred_dict(*fk(body, res.sequence), res.sequence), g, fps=fps)
    fig = ((res.guard or {}).get("attempts") or [{}])[-1].get("figures", {})
    return {"s": float(res.scale), "wa": float(aggregate([ev.per_frame["wa_mpjpe"]])),
            "energy": float(res.final_before_postproc.get("total", float("nan"))),
            "vel": fig.get("velocity_residual_mps"), "reproj": fig.get("reprojection_px_mean")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-clips", type=int, default=6)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.methods import fk, pred_dict
    from htd_refine.bench.task import _gt_dict
    from htd_refine.metrics import aggregate, evaluate_motion
    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim.scale_check import SCALE_MIN_ENERGY_GAIN

    pools = stress_pools(a.max_clips)
    if pools is None:
        return 2
    c0 = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    on = replace(c0, scale=replace(c0.scale, energy_check=False))
    off = replace(c0, scale=replace(c0.scale, calibration=False))
    rows = []
    for ci, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools):
        g = _gt_dict(gt, scene)
        args = (fk, pred_dict, evaluate_motion, aggregate)
        w = _run(refine, seq, body, cues, on, g, gt.fps, *args)
        if w["s"] == 1.0:
            continue
        wo = _run(refine, seq, body, cues, off, g, gt.fps, *args)
        init_wa = float(aggregate([evaluate_motion(pred_dict(*fk(body, seq), seq), g,
                                                   fps=gt.fps).per_frame["wa_mpjpe"]]))
        r = {"clip": gt.name, "cell": f"{kind}/{source}", "init": init, "init_wa": init_wa,
             "right_scale": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "scaled": w, "unscaled": wo}
        rows.append(r)
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:16]:16s} ok {r['right_scale']:.2f} s {w['s']:.2f} "
              f"WA init {init_wa:.0f}: {w['wa']:.0f} vs {wo['wa']:.0f} | E {w['energy']:.4g} vs "
              f"{wo['energy']:.4g} | vel {w['vel']:.3f} vs {wo['vel']:.3f} | reproj {w['reproj']:.1f} vs "
              f"{wo['reproj']:.1f}", flush=True)
    agree = sum((r["scaled"]["energy"] < r["unscaled"]["energy"]) == (r["scaled"]["wa"] < r["unscaled"]["wa"])
                for r in rows)
    keep = [r["scaled"]["energy"] < (1 - SCALE_MIN_ENERGY_GAIN) * r["unscaled"]["energy"] for r in rows]
    over = lambda v, r: v > 1.10 * r["init_wa"]  # noqa: E731
    before = sum(over(r["scaled"]["wa"], r) for r in rows)
    after = sum(over((r["scaled"] if k else r["unscaled"])["wa"], r) for r, k in zip(rows, keep))
    print(f"\n{len(rows)} tasks with a scale applied; the lower energy picked the lower WA-MPJPE in {agree}; "
          f"the rule drops {len(rows) - sum(keep)} scales; clips over WA x1.10 among these tasks: {before} -> {after}")
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
