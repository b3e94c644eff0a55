"""Does the injected camera-space offset make the init better or worse than it was? (issue 25, round 5)

    PYTHONPATH=src python benchmarks/stress_offset.py --seed 0 --from main_s0.json [--over] [--solve] [--json o0.json]

The stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``) moves every init
by a constant camera-space offset δ (:func:`htd_refine.bench.stress.camera_space_offset`); on a moving camera that
is a time-varying world offset ``R_tᵀ δ``, which can bend the init's world path towards the truth or away from it.
Per task: the init's WA-MPJPE (mm) and RTE (%) with the offset (what the per-clip ratios divide by) and without it
(the same draws, ``offset_m=None``), the refined WA-MPJPE / RTE of a bench JSON of the same seed (``--from``), the
injected δ and the robust start's mean move (m, camera space: it models the same constant δ, less a depth dead band),
and the refined / init ratios against both inits. ``--solve``: also refine the offset-free init (default
configuration) and print its ratios. A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import STRESS, STRESS_SOURCES, finish, presolve, stress_config, stress_pools  # noqa: E402
from scale_candidates import wa_rte as _metrics  # noqa: E402


def _tasks(seed, pools):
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
                    seq = simulate_init(gt, scene, init, seed, ci, body, source, cfg.offset_m, cfg.slam_scales)
                    seq0 = simulate_init(gt, scene, init, seed, ci, body, source, None, cfg.slam_scales)
                    yield gt, kind, scene, source, init, seq, seq0, make_cues(gt, scene, seq, cfg, ci, ranges), body


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", required=True, help="bench JSON of the same seed (per-clip figures)")
    ap.add_argument("--over", action="store_true", help="only the tasks over a limit")
    ap.add_argument("--solve", action="store_true", help="also refine the offset-free init")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.task import _gt_dict
    from htd_refine.bench.worst import clip_ratios, over_limits, per_clip_by_task
    from htd_refine.optim import refine

    pools = stress_pools()
    if pools is None:
        return 2
    with open(a.src) as f:
        pcs = per_clip_by_task(json.load(f))
    cfg = stress_config()
    rows = []
    for gt, kind, scene, source, init, seq, seq0, cues, body in _tasks(a.seed, pools):
        pc = pcs.get((gt.name, kind, source, init))
        if pc is None or (a.over and not over_limits(clip_ratios(pc))):
            continue
        g = _gt_dict(gt, scene)
        wa0, rte0 = _metrics(body, seq0, g, gt.fps)
        m = pc["metrics"]
        st = presolve(seq, body, cues, cfg)
        r = {"clip": gt.name, "scene": kind, "source": source, "init": init,
             "init_wa": m["init"]["wa_mpjpe"], "init_rte": m["init"]["rte"], "init_wa_no_offset": wa0,
             "init_rte_no_offset": rte0, "wa": m["htd_refine"]["wa_mpjpe"], "rte": m["htd_refine"]["rte"],
             "offset_m": seq.meta.get("camera_space_offset_m"),
             "start_move_m": (st.start_info or {}).get("offset_mean_m"), "scale": float(st.scale_res.scale)}
        if a.solve:
            r["wa_from_no_offset"], r["rte_from_no_offset"] = _metrics(body, refine(seq0, body, cues, cfg).sequence,
                                                                       g, gt.fps)
        rows.append(r)
        off, mv = np.asarray(r["offset_m"] or [0, 0, 0]), np.asarray(r["start_move_m"] or [0, 0, 0])
        tail = (f" | from no offset WA x{r['wa_from_no_offset'] / wa0:.2f} RTE x{r['rte_from_no_offset'] / rte0:.2f}"
                if a.solve else "")
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:16]:16s} init WA {r['init_wa']:.0f} (no offset {wa0:.0f}) "
              f"RTE {r['init_rte']:.2f} ({rte0:.2f}) refined WA {r['wa']:.0f} RTE {r['rte']:.2f}: "
              f"x{r['wa'] / r['init_wa']:.2f}"
              f" (x{r['wa'] / wa0:.2f}) RTE x{r['rte'] / r['init_rte']:.2f} (x{r['rte'] / rte0:.2f}) | offset "
              f"{np.round(off, 2).tolist()} start {np.round(-mv, 2).tolist()} s {r['scale']:.2f}{tail}", flush=True)
    helped = [r for r in rows if r["init_wa"] < r["init_wa_no_offset"] / 1.10]
    print(f"\n{len(rows)} tasks; the offset made the init's WA-MPJPE better by more than 10 % in {len(helped)}")
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
