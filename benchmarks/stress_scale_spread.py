"""Does a short clip's scale evidence carry its own uncertainty? (issue 25, eleventh pass)

    PYTHONPATH=src python benchmarks/stress_scale_spread.py --seed 0 --json runs/sp0.json
    python benchmarks/stress_scale_spread.py --rows runs/sp0.json runs/sp1.json ... [--applied]

For every stress task (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``;
:func:`scale_candidates.stress_cases`), the scale calibration only, as ``refine`` calls it
(:func:`htd_refine.optim.preprocess.calibrate_scale`; no start, no solve, seconds per seed): the right scale (1 / the
simulated layout scale), the applied one and its reason, and the evidence's own spread: the per-frame keypoint-size
ratios ``r`` (their count, the median, the MAD of ``log r``, the lag-1 autocorrelation of ``log r`` and the
standard error of the median's log under it), the parts and halves, the image-motion fit σ and its standard
error, the velocity estimate, the camera's travel. A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_rows  # noqa: E402


def frame_ratios(seq, body, cues) -> np.ndarray:
    """Per-frame keypoint-size ratios of the init (:func:`htd_refine.optim.scale_spread.keypoint_size_ratios`, the
    frames :func:`htd_refine.optim.scale.scale_from_keypoint_size` takes its median over)."""
    import torch

    from htd_refine.optim.refine import _betas
    from htd_refine.optim.scale_spread import keypoint_size_ratios

    d = seq.torch(device=body.device, dtype=body.dtype)
    with torch.no_grad():
        o = body(d["global_orient"], d["body_pose"], d["transl"], _betas(body, seq, body.device, body.dtype))
    R, t, K = (d[k].double().numpy() for k in ("R_w2c", "t_w2c", "K"))
    K = np.broadcast_to(K, (len(R), 3, 3)) if K.ndim == 2 else K
    kp = np.asarray(cues.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if cues.kp2d_conf is None else np.asarray(cues.kp2d_conf, np.float64)
    return keypoint_size_ratios(o.coco17.double().numpy(), R, t, K, kp, conf)[0]


def row(seed, gt, kind, source, init, seq, cues, body, cfg) -> dict:
    from htd_refine.optim.preprocess import calibrate_scale
    from htd_refine.optim.refine import _betas
    from htd_refine.optim.scale_guard import camera_travel_m
    from htd_refine.optim.scale_spread import log_median_se

    _, res = calibrate_scale(seq, body, _betas(body, seq, body.device, body.dtype), cues, cfg, body.device,
                             body.dtype)
    ev = res.evidence or {}
    fit = ev.get("motion_fit") or {}
    return {"seed": seed, "clip": gt.name, "scene": kind, "source": source, "init": init,
            "right": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "s": float(res.scale), "method": res.method,
            "reason": str(res.reason)[:120], "k": ev.get("keypoint_size_scale", res.raw_scale),
            "k_parts": ev.get("keypoint_size_parts"), "k_halves": ev.get("keypoint_size_halves"),
            "sigma": fit.get("sigma"), "sigma_se": fit.get("se"), "vel_scale": ev.get("velocity_scale"),
            "flags": [f for f in ("motion_metric", "motion_opposite", "motion_overshoot", "motion_sigma_overshoot",
                                  "velocity_contradicts") if ev.get(f)],
            "camera_travel_m": camera_travel_m(np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)),
            "T": int(seq.num_frames), **{"r_" + k: v for k, v in log_median_se(frame_ratios(seq, body, cues)).items()}}


def line(r) -> str:
    f = lambda x, p="{:.2f}": "–" if x is None or x != x else p.format(x)  # noqa: E731
    err = np.log(r["s"] / r["right"])
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:12]:12s} right {r['right']:.2f} "
            f"s {r['s']:.2f} err {err:+.3f} | k {f(r['k'])} sig {f(r['sigma'])}±{f(r['sigma_se'], '{:.3f}')} "
            f"v {f(r['vel_scale'])} | n {r.get('r_n')} mad {f(r.get('r_mad_sigma'), '{:.3f}')} rho "
            f"{f(r.get('r_rho'))} se {f(r.get('r_se_log'), '{:.3f}')} halves "
            f"{','.join(f(h) for h in (r['k_halves'] or []))} cam {r['camera_travel_m']:.2f} "
            f"{','.join(r['flags'])} | {r['reason'][:50]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+", help="JSONs of earlier runs: print them and stop")
    ap.add_argument("--applied", action="store_true", help="with --rows: only the tasks with a scale applied")
    a = ap.parse_args(argv)
    if a.rows:
        rows = [r for p in a.rows for r in json.load(open(p))]
        print("\n".join(line(r) for r in rows if not a.applied or r["s"] != 1.0))
        return 0
    # the case's clip index and scene are not this row's: (gt, kind) then (source, init, seq, cues, body)
    rows = stress_rows(a.seed, lambda case, cfg: row(a.seed, *case[1:3], *case[4:], cfg), line)
    if rows is None:
        return 2
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
