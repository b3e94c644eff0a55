"""Why do stress clips end over the limits? Each task solved with the default and with each safety step off.

    PYTHONPATH=src python benchmarks/stress_variants.py --seed 0 --from base_s0.json [--all] --json /tmp/var0.json

For the tasks of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales
0.5,2``, 6 clips x static/moving x roots/exact/slam x TRAM-/GVHMR-/Human3R-like) that a bench JSON (``--from``)
lists over a limit (WA-MPJPE > init x1.10 or RTE > init x1.50; ``--all``: every task), the refinement with the
default configuration and with the scale calibration, its guard and post-solve check (``kp_scale``), the
post-solve check alone (``no_check``), the robust start or both off (``--reason TEXT``: the tasks whose scale
reason contains TEXT instead, e.g. ``disabled`` for a scale the post-solve check dropped). Printed per task and
variant: WA-MPJPE (mm) and RTE (%) as ratios to the init's, and what the input can judge (the result guard's
figures: reprojection px, velocity-cue residual m/s, root travel m; the 2D-centroid reprojection px, where the
body's path runs in the image; the energy before post-processing; the
applied scale and whether the start moved). A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_cases, stress_pools  # noqa: E402

VARIANTS = ("default", "no_scale", "kp_scale", "no_check", "start_off", "no_scale_start_off")


def _configs(base):
    off = replace(base.scale, calibration=False)
    kp = replace(base.scale, guard=False, energy_check=False)  # the keypoint-size candidate, unguarded
    return {"default": base, "no_scale": replace(base, scale=off), "kp_scale": replace(base, scale=kp),
            "no_check": replace(base, scale=replace(base.scale, energy_check=False)),
            "start_off": replace(base, robust_start="off"),
            "no_scale_start_off": replace(base, scale=off, robust_start="off")}


def _over(pc) -> bool:
    from htd_refine.bench.worst import clip_ratios, over_limits

    return over_limits(clip_ratios(pc))


def _scaled(pc) -> bool:
    return abs(float(pc["refine"].get("htd_refine", {}).get("scale", 1.0)) - 1.0) > 1e-9


def _centroid_px(seq, body, cues):
    """Median over frames of the projected joints' weighted 2D centroid's distance to the keypoints' (px): where
    the body's path runs in the image, not its size or pose."""
    import numpy as np

    from htd_refine.optim.guard import _coco_cam
    from htd_refine.optim.robust_start import keypoint_misfit

    if cues is None or cues.kp2d is None:
        return None
    kp = np.asarray(cues.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if cues.kp2d_conf is None else np.asarray(cues.kp2d_conf, np.float64)
    e, _, good = keypoint_misfit(_coco_cam(body, seq)[0], np.asarray(seq.K, np.float64), kp, conf, centroid=True)
    return float(np.nanmedian(e)) if good.any() else None


def _score(res, g, fps, body, cues=None):
    from htd_refine.bench.methods import fk, pred_dict
    from htd_refine.metrics import aggregate, evaluate_motion

    ev = evaluate_motion(pred_dict(*fk(body, res.sequence), res.sequence), g, fps=fps)
    g_att = (res.guard or {}).get("attempts") or [{}]
    fig = g_att[-1].get("figures", {})
    return {"wa": float(aggregate([ev.per_frame["wa_mpjpe"]])), "rte": float(aggregate([ev.per_frame["rte"]])),
            "reproj_centroid": _centroid_px(res.sequence, body, cues),
            "s": float(res.scale), "start": bool((res.start or {}).get("applied")),
            "guard": (res.guard or {}).get("status", "off"),
            "energy": float((res.final_before_postproc or {}).get("total", float("nan"))),
            "reproj": fig.get("reprojection_px_mean"), "vel": fig.get("velocity_residual_mps"),
            "travel": fig.get("root_travel_m"), "input": (res.guard or {}).get("input", {}),
            "scale_reason": (res.scale_info or {}).get("reason", "")[:90],
            "start_info": {k: v for k, v in (res.start or {}).items() if isinstance(v, (int, float, bool))}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", help="bench JSON of the same seed: its over-limit tasks are solved")
    ap.add_argument("--all", action="store_true", help="every task, not only the over-limit ones")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--reason", help="select the tasks whose scale reason in --from contains this")
    ap.add_argument("--scaled", action="store_true",
                    help="the over-limit tasks and every task whose refinement in --from applied a scale")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.methods import METHOD, fk, pred_dict, refine_config
    from htd_refine.bench.task import _gt_dict
    from htd_refine.bench.worst import task_key
    from htd_refine.metrics import aggregate, evaluate_motion
    from htd_refine.optim import refine

    pools = stress_pools()
    if pools is None:
        return 2
    want = None
    if a.src and not a.all:
        with open(a.src) as f:
            pcs = json.load(f)["_meta"]["per_clip"]
        pick = (lambda p: a.reason in str(p["refine"].get("htd_refine", {}).get("scale_reason", ""))) if a.reason \
            else (lambda p: _over(p) or _scaled(p)) if a.scaled else _over
        want = {task_key(p) for p in pcs if pick(p)}
    configs = _configs(refine_config(METHOD["htd_refine"], 1500, "lm"))
    rows = []
    for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools, want):
        g = _gt_dict(gt, scene)
        ev0 = evaluate_motion(pred_dict(*fk(body, seq), seq), g, fps=gt.fps)
        r = {"clip": gt.name, "scene": kind, "source": source, "init": init,
             "right_scale": 1.0 / float(seq.meta.get("camera_scale", 1.0)),
             "offset_m": seq.meta.get("camera_space_offset_m"),
             "init_wa": float(aggregate([ev0.per_frame["wa_mpjpe"]])),
             "init_rte": float(aggregate([ev0.per_frame["rte"]]))}
        for v in a.variants.split(","):
            r[v] = _score(refine(seq, body, cues, configs[v]), g, gt.fps, body, cues)
        rows.append(r)
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:18]:18s} right s {r['right_scale']:.2f} "
              f"init WA {r['init_wa']:.0f} RTE {r['init_rte']:.2f}", flush=True)
        for v in a.variants.split(","):
            x = r[v]
            print(f"    {v:18s} WA x{x['wa'] / r['init_wa']:.2f} RTE x{x['rte'] / r['init_rte']:.2f} "
                  f"s {x['s']:.2f} start {int(x['start'])} {x['guard']:8s} E {x['energy']:.4g} "
                  f"rep {x['reproj'] or float('nan'):.1f} vel {x['vel'] or float('nan'):.3f} "
                  f"centroid {x['reproj_centroid'] or float('nan'):.1f} travel {x['travel'] or float('nan'):.2f} | "
                  f"{x['scale_reason'][:60]}", flush=True)
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
