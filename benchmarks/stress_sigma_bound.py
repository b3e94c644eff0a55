"""Held-out check of the loose-σ bound (issue 25, sixth pass): where does it act, and what does it change?

    PYTHONPATH=src python benchmarks/stress_sigma_bound.py --seeds 7,8,9,10,11

For every task of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales
0.5,2``, :func:`scale_candidates.stress_cases`) of each seed, the default pre-processing only (cheap); where the
bound of :data:`htd_refine.optim.scale_motion.MOTION_SIGMA_LOOSE_SE` acts (``evidence["motion_sigma_overshoot"]``),
the task is refined with the default configuration and with the bound off, and the WA-MPJPE / RTE ratios to the
init are printed for both (no bench JSON needed). A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, presolve, stress_cases, stress_config, stress_pools  # noqa: E402
from scale_candidates import wa_rte as _metrics  # noqa: E402


def _without_bound(refine, seq, body, cues, cfg):
    from htd_refine.optim import scale_motion

    kept = scale_motion.MOTION_SIGMA_LOOSE_SE
    scale_motion.MOTION_SIGMA_LOOSE_SE = None
    try:
        return refine(seq, body, cues, cfg)
    finally:
        scale_motion.MOTION_SIGMA_LOOSE_SE = kept


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="7,8,9,10,11")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine

    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        n = 0
        for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(seed, pools):
            n += 1
            st = presolve(seq, body, cues, cfg)
            ev = st.scale_res.evidence
            if not ev.get("motion_sigma_overshoot"):
                continue
            g = _gt_dict(gt, scene)
            wa0, rte0 = _metrics(body, seq, g, gt.fps)
            on, off = refine(seq, body, cues, cfg), _without_bound(refine, seq, body, cues, cfg)
            (wn, rn), (wf, rf) = _metrics(body, on.sequence, g, gt.fps), _metrics(body, off.sequence, g, gt.fps)
            fit = ev.get("motion_fit") or {}
            r = {"seed": seed, "clip": gt.name, "scene": kind, "source": source, "init": init,
                 "right_scale": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "k": ev.get("keypoint_size_scale"),
                 "sigma": fit.get("sigma"), "sigma_rel_se": fit.get("se", 0.0) / max(fit.get("sigma", 1.0), 1e-9),
                 "off": {"s": float(off.scale), "wa_ratio": wf / wa0, "rte_ratio": rf / rte0},
                 "on": {"s": float(on.scale), "wa_ratio": wn / wa0, "rte_ratio": rn / rte0}}
            rows.append(r)
            print(f"seed {seed} {init:7s} {kind}/{source:5s} {gt.name[:18]:18s} right {r['right_scale']:.2f} "
                  f"k {r['k']:.2f} sigma {r['sigma']:.2f} ± {r['sigma_rel_se']:.1%} | bound off: s {off.scale:.2f} "
                  f"WA x{wf / wa0:.2f} RTE x{rf / rte0:.2f} | on: s {on.scale:.2f} WA x{wn / wa0:.2f} "
                  f"RTE x{rn / rte0:.2f}", flush=True)
        print(f"seed {seed}: {n} tasks, the bound acted on {sum(r['seed'] == seed for r in rows)}", flush=True)
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
