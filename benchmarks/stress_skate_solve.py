"""Do the refined motion's planted feet slide less under the right layout scale? (issue 25, seventh pass)

    PYTHONPATH=src python benchmarks/stress_skate_solve.py --seed 0 --from main_s0.json [--json sk0.json]

The solve fits camera space (keypoints, velocity cue) under any layout scale; the world path inherits the
scale, so on a moving camera a wrong scale makes a foot that is planted in the image slide in the world. For
every stress task (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``;
:func:`scale_candidates.stress_cases`) whose default refinement in ``--from`` applied a scale or ended over a
limit: the refinement with the default configuration and with the scale calibration off (``--no-postproc``:
both without the post-processing, whose contact lock hides part of the slide). Of each: WA-MPJPE / RTE (mm,
%) and, with no ground truth, the planted feet's robust world speed (``skate``, m/s;
:func:`htd_refine.optim.scale_skate.planted_feet_speed`: a toe or heel within 3 cm of the lowest of the four,
heights relative to the pelvis, planted over a 4-frame window) and the spread of their world height (``h``, m).
The summary counts how often the lower skate picks the run with the lower WA-MPJPE, and what keeping the
lower-skate run does to the clips over a limit among these tasks. A diagnosis tool: it does not change what
``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_cases, stress_config, stress_pools, wa_rte  # noqa: E402
from stress_plausibility import foot_terms, height_spread  # noqa: E402
from stress_skate_compose import over  # noqa: E402


def refined_physics(seq, body) -> dict:
    """Planted-feet world speed (m/s, :func:`htd_refine.optim.scale_skate.planted_feet_speed`, what the post-solve
    check compares) and the planted feet's height spread (m) of a refined sequence."""
    from htd_refine.bench.methods import fk
    from htd_refine.optim.scale_skate import planted_feet_speed

    joints, feet = fk(body, seq)
    C0 = np.zeros(3)
    _, _, w, pc0, rel, stance = foot_terms(joints, feet, C0)
    return {"skate": planted_feet_speed(joints[:, 0], feet, float(seq.fps)),
            "h": height_spread(1.0, pc0, rel, stance, C0), "planted_windows": float(w.sum())}


def camera_travel(seq) -> float:
    """m: how far the input camera's centre travels from its first position (the scale guard's measure)."""
    from htd_refine.optim.scale_guard import camera_travel_m

    return camera_travel_m(seq.R_w2c, seq.t_w2c)


def _solve(refine, seq, body, cues, cfg, g, fps) -> dict:
    res = refine(seq, body, cues, cfg)
    wa, rte = wa_rte(body, res.sequence, g, fps)
    return {"s": float(res.scale), "wa": wa, "rte": rte, **refined_physics(res.sequence, body)}


def _pick(rows, key):
    """Per row the run (``scaled``/``unscaled``) with the lower ``key``."""
    return ["scaled" if r["scaled"][key] <= r["unscaled"][key] else "unscaled" for r in rows]


def summary(rows) -> str:
    sel = [r for r in rows if r["scaled"]["s"] != 1.0]
    if not sel:
        return "no task with a scale applied"
    best = _pick(sel, "wa")
    lines = []
    for key in ("skate", "h"):
        pick = _pick(sel, key)
        agree = sum(p == b for p, b in zip(pick, best))
        switched = [(r, p) for r, p in zip(sel, pick) if p == "unscaled"]
        better = sum(r["unscaled"]["wa"] < r["scaled"]["wa"] for r, _ in switched)
        n_over = sum(over(r, "scaled") for r in sel)
        n_after = sum(over(r, p) for r, p in zip(sel, pick))
        lines.append(f"{key}: over {len(sel)} tasks with a scale, the lower {key} picks the lower-WA run in {agree}; "
                     f"keeping the lower-{key} run switches {len(switched)} ({better} better, "
                     f"{len(switched) - better} worse); clips over a limit among them {n_over} -> {n_after}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", required=True, help="bench JSON of the same seed")
    ap.add_argument("--no-postproc", action="store_true", help="both solves without the post-processing")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.task import _gt_dict
    from htd_refine.bench.worst import clip_ratios, over_limits, task_key
    from htd_refine.optim import refine

    pools = stress_pools()
    if pools is None:
        return 2
    with open(a.src) as f:
        pcs = json.load(f)["_meta"]["per_clip"]
    want = {task_key(p) for p in pcs if over_limits(clip_ratios(p))
            or abs(float(p["refine"].get("htd_refine", {}).get("scale", 1.0)) - 1.0) > 1e-9}
    base = replace(stress_config(), postproc=not a.no_postproc)
    off = replace(base, scale=replace(base.scale, calibration=False))
    rows = []
    for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools, want):
        g = _gt_dict(gt, scene)
        iw, ir = wa_rte(body, seq, g, gt.fps)
        r = {"clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw, "init_rte": ir,
             "right": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "camera_travel_m": camera_travel(seq),
             "scaled": _solve(refine, seq, body, cues, base, g, gt.fps),
             "unscaled": _solve(refine, seq, body, cues, off, g, gt.fps)}
        rows.append(r)
        x, y = r["scaled"], r["unscaled"]
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:14]:14s} right {r['right']:.2f} s {x['s']:.2f} | WA x"
              f"{x['wa'] / iw:.2f} vs x{y['wa'] / iw:.2f} RTE x{x['rte'] / ir:.2f} vs x{y['rte'] / ir:.2f} | skate "
              f"{x['skate']:.3f} vs {y['skate']:.3f} | h {x['h']:.3f} vs {y['h']:.3f}", flush=True)
    print(summary(rows))
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
