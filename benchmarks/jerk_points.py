"""E_jerk on COCO-17 vs on every skeleton joint + the foot points, at the optimum of the energy.

    PYTHONPATH=src python benchmarks/jerk_points.py [--frames 120] [--seeds 0 1 2]

The synthetic walk of tests/optim/test_refine.py (HMR-like per-frame jitter, exact cues from
the clean motion, camera smoothing and scale calibration off, no post-processing), solved to
convergence (the LM solver when it is available, else L-BFGS, in float64) for each
``RefineConfig.energy.jerk_points`` choice. Prints 24-joint Jitter (10 m/s³), FS (mm, the four foot
points against the clean motion's contacts) and per-joint error (mm, 24 joints and COCO-17).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tests.helpers


def solve(seq, body, cues, which, solver):
    from htd_refine.optim import CameraConfig, EnergyConfig, RefineConfig, ScaleConfig, SolverConfig, refine

    kw = dict(postproc=False, progress=False, camera=CameraConfig(smoothing=0.0), scale=ScaleConfig(calibration=False),
              energy=EnergyConfig(jerk_points=which), dtype=torch.float64)
    if solver == "lbfgs":
        return _lbfgs(seq, body, cues, which)
    return refine(seq, body, cues, RefineConfig(solver=SolverConfig(method=solver), **kw)).sequence


def _lbfgs(seq, body, cues, which):
    """L-BFGS (strong Wolfe) on refine()'s own energy until it stops improving."""
    from htd_refine.optim.energy import CueTensors, jerk_points, total_energy

    body = body.double()
    d = seq.torch(dtype=torch.float64)
    init = {k: d[k].clone() for k in ("body_pose", "global_orient", "transl")}
    q = {k: v.clone().requires_grad_(True) for k, v in init.items()}
    tg = CueTensors.from_cues(cues, dtype=torch.float64)

    def energy():
        o = body(q["global_orient"], q["body_pose"], q["transl"])
        return total_energy(o.coco17, q, init, d["R_w2c"], d["t_w2c"], d["K"], seq.fps, tg,
                            jerk_world=jerk_points(o, which))[0]

    opt = torch.optim.LBFGS(list(q.values()), lr=1, max_iter=3000, max_eval=4000, history_size=50,
                            tolerance_grad=1e-10, tolerance_change=1e-15, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        e = energy()
        e.backward()
        return e

    opt.step(closure)
    return seq.replace(**{k: v.detach().numpy().astype(np.float32) for k, v in q.items()})


def main(argv=None) -> int:
    from htd_refine.body import pose_sequence
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.metrics.motion import foot_sliding, jitter
    from tests.helpers.walks import exact_cues, make_walk

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--solver", default="lbfgs", help="lbfgs (here) or a SolverConfig.method name")
    p.add_argument("--sets", nargs="+", default=["coco17", "all", "all+coco17"])
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    body = SkeletonBody("smpl")
    clean = make_walk(args.frames)
    cues = exact_cues(body, clean)
    gt = pose_sequence(body, clean).to_numpy()
    rows = {"init": []}
    for seed in args.seeds:
        noisy = make_walk(args.frames, seed=seed, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
        outs = {"init": noisy}
        for which in args.sets:
            outs[which] = solve(noisy, body, cues, which, args.solver)
        for name, s in outs.items():
            o = pose_sequence(body.float(), s).to_numpy()
            rows.setdefault(name, []).append((
                jitter(o["joints"], clean.fps), foot_sliding(o["feet"], gt["feet"]),
                1000 * np.linalg.norm(o["joints"] - gt["joints"], axis=-1).mean(),
                1000 * np.linalg.norm(o["coco17"] - gt["coco17"], axis=-1).mean()))
    print(f"{args.frames}-frame walk, seeds {args.seeds}, solver {args.solver} (mean over seeds)")
    print(f"{'E_jerk on':<12} {'Jitter-24':>9} {'FS mm':>7} {'err-24 mm':>9} {'err-COCO mm':>11}")
    for name, r in rows.items():
        m = np.mean(r, axis=0)
        print(f"{name:<12} {m[0]:9.2f} {m[1]:7.2f} {m[2]:9.2f} {m[3]:11.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
