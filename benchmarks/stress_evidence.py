"""What does the input show of each stress clip before the solve? (issue 25, fifth pass)

    PYTHONPATH=src python benchmarks/stress_evidence.py --seed 0 --from main_s0.json [--over] [--json ev0.json]

For every task of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales
0.5,2``, the tasks of :func:`scale_candidates.stress_cases`), the default refinement's pre-processing only
(:func:`htd_refine.optim.preprocess.preprocess`: scale calibration, camera policy, robust start; no solve),
joined with the per-clip ratios refined / init of WA-MPJPE and RTE of a bench JSON of the same seed
(``--from``). Printed per task: the right scale (1 / the simulated layout scale), the applied scale and its
method, keypoint size ``k`` and its parts, the image-motion fit's σ, its standard error and depth offset δz
(m), the velocity estimate of the scale and the change of the velocity residual at the candidate (where the
scale guard computed them), the camera's travel (m), whether the robust start moved the init and its 2D
centroid misfit (× the box height), the ratios and the scale reason. ``--over``: only the tasks over a limit
(WA-MPJPE > init × 1.10 or RTE > init × 1.50). A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, presolve, stress_config, stress_pools, stress_with_records  # noqa: E402


def _row(seq, scale_res, start, pc) -> dict:
    ev = scale_res.evidence
    fit = ev.get("motion_fit") or {}
    m = pc["metrics"]
    a, i = m["htd_refine"], m["init"]
    k = ev.get("keypoint_size_scale", scale_res.raw_scale if scale_res.method == "keypoint size" else None)
    return {"right": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "s": float(scale_res.scale),
            "method": scale_res.method, "reason": scale_res.reason, "k": k, "k_parts": ev.get("keypoint_size_parts"),
            "sigma": fit.get("sigma"), "sigma_se": fit.get("se"), "delta_z_m": (fit.get("delta_m") or [None] * 3)[2],
            "velocity_scale": ev.get("velocity_scale"), "velocity_gain": ev.get("velocity_gain"),
            "camera_travel_m": ev.get("camera_travel_m"), "start_applied": bool(start.get("applied")),
            "start_misfit_rel": start.get("misfit_rel"), "wa_ratio": a["wa_mpjpe"] / i["wa_mpjpe"],
            "rte_ratio": (a["rte"] or 0.0) / (i["rte"] or float("inf"))}


def _f(x, fmt="{:.2f}") -> str:
    return "–" if x is None or x != x else fmt.format(x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", required=True, help="bench JSON of the same seed (per-clip ratios)")
    ap.add_argument("--over", action="store_true", help="only the tasks over a limit")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from htd_refine.bench.worst import clip_ratios, over_limits

    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    rows = []
    for (_, gt, kind, _scene, source, init, seq, cues, body), pc in stress_with_records(a.seed, a.src, pools):
        st = presolve(seq, body, cues, cfg)
        r = {"clip": gt.name, "scene": kind, "source": source, "init": init,
             **_row(seq, st.scale_res, st.start_info, pc)}
        rows.append(r)
        if a.over and not over_limits(clip_ratios(pc)):
            continue
        parts = ",".join(f"{p:.2f}" for p in (r["k_parts"] or []))
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:16]:16s} right {r['right']:.2f} s {r['s']:.2f} k {_f(r['k'])} "
              f"({parts}) sigma {_f(r['sigma'])} se {_f(r['sigma_se'], '{:.3f}')} dz {_f(r['delta_z_m'], '{:+.2f}')} "
              f"v {_f(r['velocity_scale'])} dvel {_f(r['velocity_gain'], '{:+.2f}')} cam {_f(r['camera_travel_m'])} "
              f"start {int(r['start_applied'])} misfit {_f(r['start_misfit_rel'])} | WA x{r['wa_ratio']:.2f} "
              f"RTE x{r['rte_ratio']:.2f} | {r['reason'][:70]}", flush=True)
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
