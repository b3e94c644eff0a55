"""Body shape estimated from the input (htd_refine.optim.shape) against the true shape, on the dev benchmark pool.

    PYTHONPATH=src python benchmarks/shape_estimate.py --json /tmp/shape.json
    PYTHONPATH=src python benchmarks/shape_estimate.py --max-clips 2 --statures 0.9,1.1 --inits tram,gvhmr
    # round 4 (docs/results.md, "Body shape"): the floor evidence at the true floor, a SLAM world, a given height
    # (round 5: the floor's rays of both planted feet, pitch-weighted, are the default; --floor-feet lower
    #  --floor-pitch-weight 0 is round 4's rule)
    PYTHONPATH=src python benchmarks/shape_estimate.py --statures 0.9,1.0,1.1 --methods none --seed S
        --camera-source exact|slam --floor on --floor-ground gt [--floor-deadband 0.04]
    PYTHONPATH=src python benchmarks/shape_estimate.py --statures 0.9,1.0,1.1 --methods none --seed S --height true
    # round 10: no ground: stances triangulated from a moving given camera (--parallax on)
    PYTHONPATH=src python benchmarks/shape_estimate.py --statures 0.9,1.1 --methods none --seed S
        --camera-source exact --parallax on
    PYTHONPATH=src python benchmarks/shape_estimate.py --table --seeds S,T --max-clips 2 --sources exact --wa-clips 2
        [--parallax on|off] [--parallax-rule '{"min_stances": 3}']  # round 11
    # round 6: refine --ground y=H's rule (--floor-rule on), and the issue's check as written, a row per
    # (camera source x ground known x height given)
    PYTHONPATH=src python benchmarks/shape_estimate.py --statures 0.9,1.0,1.1 --methods none --seed S
        --camera-source exact --floor on --floor-ground gt --floor-rule on [--floor-transport on]  # round 7, opt-in
        [--floor-still image]  # round 8: the planted test of rounds 4-7 (world, the default, sees moving cameras)
        [--floor-transport on]  # round 9: round 8's rule with the transport (opt-in; rejected held out)
    PYTHONPATH=src python benchmarks/shape_estimate.py --table --seeds 3,4,5 --wa-clips 1 --json /tmp/table.json

With ``--floor on`` each task's row also holds the 2D estimate's error (``bone_err_mean_2d``), the floor given
(``floor_y``) and the init's true in-camera pelvis depth error (``true_depth_factor``), and the tasks the floor
evidence made worse / better are counted.

For every dev-pool test clip (``htd-refine bench``'s default subsets), each stature factor (the
subject's bone lengths × 0.9 / × 1.1 the open body's mean: its ``stature`` shape coefficient set so
that the mean rest bone length has that factor; the ground-truth motion is re-posed with that
shape, its feet kept on the ground), both scenes (static, moving camera recovered from the roots)
and the TRAM-/GVHMR-like inits with the benchmark's simulated cues and 2D keypoints:

* ``mean``: refinement with the body's mean shape (what an input whose ``betas`` the body cannot
  use got before);
* ``true``: refinement with the true shape;
* ``estimated``: the shape from :func:`htd_refine.optim.shape.estimate_shape` on the init and its
  2D keypoints, then refinement with it.

Printed: the estimated bone lengths against the truth (mean and max relative error over the 23
SMPL bones, per subject), and WA-MPJPE / MPJAE / FS per method pooled as the benchmark pools them.
Targets (issue 24): bone lengths within 3 % of the truth, WA-MPJPE at most 5 % above the true shape's.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np


def bone_lengths(body, betas) -> np.ndarray:
    import torch

    from htd_refine.conventions import SMPL_PARENTS

    J = body.rest_joints(None if betas is None else torch.as_tensor(np.asarray(betas, np.float32))).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


def stature_betas(body, factor: float) -> np.ndarray:
    """Betas along the stature direction whose mean rest bone-length factor is ``factor`` (bisection)."""
    L0 = bone_lengths(body, None)
    lo, hi = -6.0, 6.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        b = np.zeros(body.num_betas, np.float32)
        b[0] = mid
        (lo, hi) = (mid, hi) if (bone_lengths(body, b) / L0).mean() < factor else (lo, mid)
    b = np.zeros(body.num_betas, np.float32)
    b[0] = 0.5 * (lo + hi)
    return b


def floor_height(kind: str, gt, seq, body) -> float:
    """The floor (m, world y) given to the floor evidence (``--floor-ground``; module docstring)."""
    import torch

    from htd_refine.body import pose_sequence
    from htd_refine.metrics.feet import fit_ground

    if kind == "zero":
        return 0.0
    if kind == "gt":  # a level plane through the true planted feet (the exact camera's world is the truth's)
        h = float(fit_ground(np.asarray(gt.feet, np.float64), float(gt.fps), level=True).height)
        s = float(seq.meta.get("camera_scale", 1.0))  # a SLAM world: scaled by s about its first camera centre
        if s != 1.0:
            from htd_refine.conventions import camera_centres

            c0 = float(camera_centres(np.asarray(seq.R_w2c, np.float64)[:1], np.asarray(seq.t_w2c, np.float64)[:1])
                       [0, 1])
            h = c0 + s * (h - c0)
        return h
    with torch.no_grad():
        feet = pose_sequence(body, seq).feet.double().cpu().numpy()
    return float(fit_ground(feet, float(seq.fps), level=True).height)


def init_depth_error(gt, scene, seq, body) -> float:
    """Median over frames of the init's in-camera pelvis depth / the truth's (the scene's camera): the depth error
    the floor evidence should find (1 = exact)."""
    import torch

    from htd_refine.body import pose_sequence
    from htd_refine.conventions import world_to_camera

    with torch.no_grad():
        p = pose_sequence(body, seq).joints[:, 0].double().cpu().numpy()
    z_i = world_to_camera(p, np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64))[:, 2]
    z_t = world_to_camera(np.asarray(gt.joints, np.float64)[:, 0], np.asarray(scene.R_w2c, np.float64),
                          np.asarray(scene.t_w2c, np.float64))[:, 2]
    return float(np.median(z_i / z_t))


def reshape_gt(gt, body, betas):
    """The GT motion re-posed with ``betas``, lifted so its lowest foot point keeps the original height."""
    import torch

    from htd_refine.body import pose_sequence

    def fk(tr):
        s = dataclasses.replace(gt, transl=tr, betas=betas).to_sequence(np.tile(np.eye(3), (gt.num_frames, 1, 1)),
                                                                         np.zeros((gt.num_frames, 3)), np.eye(3))
        return pose_sequence(body, s)

    with torch.no_grad():
        o = fk(gt.transl)
        dy = float(np.min(gt.feet[..., 1]) - o.feet.double().numpy()[..., 1].min())
        tr = gt.transl + np.array([0.0, dy, 0.0])
        o = fk(tr)
    return dataclasses.replace(gt, transl=tr.astype(gt.transl.dtype), betas=betas, joints=o.joints.double().numpy(),
                               coco17=o.coco17.double().numpy(), feet=o.feet.double().numpy())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mocap", type=Path, default=None, help="motion-capture root (default: <data>/mocap)")
    ap.add_argument("--max-clips", type=int, default=4)
    ap.add_argument("--train-clips", type=int, default=4)
    ap.add_argument("--max-frames", type=int, default=240)
    ap.add_argument("--statures", default="0.9,1.1")
    ap.add_argument("--inits", default="tram,gvhmr")
    ap.add_argument("--scenes", default="static,moving")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--camera-source", default="roots", choices=("roots", "exact", "slam"),
                    help="the init's camera (htd_refine.bench.simulate.apply_camera_source): recovered from the roots "
                         "(default, as GVHMR users do), the scene's exact camera, or a SLAM-like one")
    ap.add_argument("--methods", default="mean,true,estimated",
                    help="refinements to run (a subset of mean,true,estimated; bone errors need none)")
    ap.add_argument("--robust", type=float, default=None,
                    help="estimate_shape's robust (Cauchy scale of the bone residuals; default: the function's; "
                         "0 = least squares)")
    ap.add_argument("--depth-prior", type=float, default=None,
                    help="estimate_shape's depth_prior (prior weight on the init's log depth factor; default: the "
                         "function's; 0 = the init's depth taken as exact, as before)")
    ap.add_argument("--floor", choices=("on", "off"), default=None,
                    help="estimate_shape's floor evidence (planted-foot rays meeting y = 0 correct the init's depth "
                         "where the camera is not recovered from the roots; default: the function's, off)")
    ap.add_argument("--floor-weight", type=float, default=None,
                    help="estimate_shape's floor_weight (share, in log, of the floor's depth error applied; default 1)")
    ap.add_argument("--floor-ground", choices=("zero", "gt", "init"), default="zero",
                    help="the floor height the floor evidence is given: zero (y = 0, the benchmark's floor: the clip's "
                         "lowest foot point), gt (the ground a user would give: a level plane fitted to the true "
                         "planted feet, what `refine --ground y=H` passes), init (optim/ground's robust plane fitted "
                         "to the init's own planted feet)")
    ap.add_argument("--floor-deadband", type=float, default=None,
                    help="estimate_shape's floor_deadband (a depth error the floor finds within +-it is not applied; "
                         "default 0; refine uses optim.shape.FLOOR_DEADBAND with a given ground)")
    ap.add_argument("--floor-feet", choices=("lower", "both"), default=None,
                    help="estimate_shape's floor_feet: the rays of every planted foot (both, the default since round "
                         "5) or only each frame's lower foot (lower, round 4)")
    ap.add_argument("--floor-pitch-weight", type=float, default=None,
                    help="estimate_shape's floor_pitch_weight: rays weighted by tan(angle below the horizon)^P "
                         "(default 1 since round 5; 0 = round 4's plain median)")
    ap.add_argument("--floor-rule", choices=("on", "off"), default="off",
                    help="on: the floor's share from the rays' count and spread (optim.shape.FLOOR_RULE, refine "
                         "--ground y=H's default since round 6; --floor-deadband then unused); off: the dead band")
    ap.add_argument("--floor-transport", choices=("on", "legs", "off"), default=None,
                    help="the rays' factor carried from their frames to all frames by the 2D size factor's variation "
                         "(round 7; legs: the thighs' and shins' only); default: optim.shape.FLOOR_TRANSPORT "
                         "(refine --ground y=H's, off) with --floor-rule on, else off")
    ap.add_argument("--floor-still", choices=("image", "world"), default=None,
                    help="the rays' planted test: the ankle keypoint still in the image (image, rounds 4-7) or still "
                         "against where its ray's floor point projects in the next frame (world, whatever the camera's "
                         "motion); default: optim.shape.FLOOR_STILL (refine --ground y=H's, world since round 8) with "
                         "--floor-rule on, else image")
    ap.add_argument("--parallax", choices=("on", "off"), default=None,
                    help="round 10: stances of a planted foot triangulated from a moving given camera correct the "
                         "init's depth where no ground is given (optim.shape_parallax, optim.shape.PARALLAX_RULE); "
                         "default: optim.shape.PARALLAX (shape_for_input's) for --table, else off")
    ap.add_argument("--parallax-rule", default=None,
                    help="round 11: JSON of ParallaxRule keyword arguments replacing optim.shape.PARALLAX_RULE for "
                         "this run, e.g. '{\"min_stances\": 3}' (benchmarks/shape_parallax_screen.py)")
    ap.add_argument("--height", choices=("off", "true"), default="off",
                    help="true: the subject's true standing height given (estimate_shape(height=...), as "
                         "`refine --height M`)")
    ap.add_argument("--table", action="store_true",
                    help="the issue's shape check as written: one row per (camera source x ground known x height "
                         "given), through refine's own shape_for_input (benchmarks/shape_table.py)")
    ap.add_argument("--seeds", default="0", help="--table: seeds pooled in each row")
    ap.add_argument("--sources", default="roots,exact,slam", help="--table: camera sources")
    ap.add_argument("--wa-clips", type=int, default=1,
                    help="--table: WA-MPJPE (estimate over true shape) on the first N clips of each seed (0: none)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.runner import (
        BenchConfig,
        _fk,
        _gt_dict,
        _pred,
        cue_ranges,
        make_cues,
        make_scene_for,
        simulate_init,
    )
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools
    from htd_refine.data import data_dir
    from htd_refine.metrics import aggregate, evaluate_motion
    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim import shape as _shape
    from htd_refine.optim.shape import FLOOR_RULE, FLOOR_STILL, FLOOR_TRANSPORT, estimate_shape
    from htd_refine.optim.shape_parallax import ParallaxRule

    if a.parallax_rule:  # shape_for_input (the --table) reads the module's rule at each call
        import json

        _shape.PARALLAX_RULE = ParallaxRule(**json.loads(a.parallax_rule))
    PARALLAX_RULE = _shape.PARALLAX_RULE
    from htd_refine.optim.shape_height import standing_height

    if not (a.mocap or data_dir() / "mocap").is_dir():
        print(
            f"no motion capture under {a.mocap or data_dir() / 'mocap'} (set HTD_REFINE_DATA or --mocap)",
            file=sys.stderr,
        )
        return 2
    test, train = dev_pools(a.mocap, a.max_clips, a.train_clips, a.max_frames)
    print(f"{len(test)} test clips, {len(train)} training clips", flush=True)
    if a.table:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import shape_table

        t0 = time.perf_counter()
        out = {"rows": shape_table.run_table(a, test, train, SkeletonBody(family=test[0].family),
                                             sys.modules[__name__]),
               "seconds": time.perf_counter() - t0, "seeds": a.seeds, "statures": a.statures}
        out["machine"] = {"loadavg": os.getloadavg(), "cpus": os.cpu_count(), "torch": torch.__version__, "threads": 1}
        print(f"machine: {out['machine']}, {out['seconds']:.0f} s")
        if a.json:
            from htd_refine.io.atomic import save_json

            save_json(a.json, out)
        return 0
    cfg = BenchConfig(scenes=a.scenes.split(","), inits=a.inits.split(","), seed=a.seed, cues="sim", progress=False)
    body = SkeletonBody(family=test[0].family)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg) if train else None
    rcfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    L_mean = bone_lengths(body, None)
    rows, per = [], {}
    t0 = time.perf_counter()
    for f in [float(x) for x in a.statures.split(",")]:
        b_true = stature_betas(body, f)
        L_true = bone_lengths(body, b_true)
        for ci, gt0 in enumerate(test):
            gt = reshape_gt(gt0, body, b_true)
            for kind in cfg.scenes:
                scene = make_scene_for(gt, kind, cfg.seed, ci)
                for init in cfg.inits:
                    init_seq = simulate_init(gt, scene, init, cfg.seed, ci, body, source=a.camera_source)
                    cues = make_cues(gt, scene, init_seq, cfg, ci, ranges)
                    s_in = init_seq.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, betas=None)
                    opts = {**({} if a.robust is None else {"robust": a.robust}),
                            **({} if a.depth_prior is None else {"depth_prior": a.depth_prior})}
                    fy = floor_height(a.floor_ground, gt, s_in, body)
                    est = estimate_shape(s_in, body, **opts,
                                         **({} if a.floor is None else {"floor": a.floor == "on", "floor_y": fy}),
                                         **({} if a.floor_weight is None else {"floor_weight": a.floor_weight}),
                                         **({} if a.floor_deadband is None else {"floor_deadband": a.floor_deadband}),
                                         **({} if a.floor_feet is None else {"floor_feet": a.floor_feet}),
                                         **({"floor_rule": FLOOR_RULE} if a.floor_rule == "on" else {}),
                                         floor_transport=({"on": True, "legs": "legs"}.get(a.floor_transport, False)
                                                          if a.floor_transport
                                                          else a.floor_rule == "on" and FLOOR_TRANSPORT),
                                         floor_still=a.floor_still or (FLOOR_STILL if a.floor_rule == "on"
                                                                       else "image"),
                                         **({} if a.floor_pitch_weight is None
                                            else {"floor_pitch_weight": a.floor_pitch_weight}),
                                         **({"height": standing_height(body, b_true)} if a.height == "true" else {}),
                                         **({"parallax": PARALLAX_RULE} if a.parallax == "on" else {}))
                    L_est = bone_lengths(body, est.betas)
                    rel = np.abs(L_est / L_true - 1)
                    rel2d = rel if a.floor != "on" and a.parallax != "on" else np.abs(
                        bone_lengths(body, estimate_shape(s_in, body, **opts).betas) / L_true - 1)
                    g = _gt_dict(gt, scene)
                    d = per.setdefault(f"x{f:g}", {})
                    for m, betas in (("mean", None), ("true", b_true), ("estimated", est.betas)):
                        if m not in a.methods.split(","):
                            continue
                        s = init_seq.replace(betas=betas)
                        res = refine(s, body, cues, rcfg)
                        j, ft = _fk(body, res.sequence)
                        ev = evaluate_motion(_pred(j, ft, res.sequence), g, fps=gt.fps)
                        for k in ("wa_mpjpe", "mpjae", "fs"):
                            d.setdefault(m, {}).setdefault(k, []).append(np.asarray(ev.per_frame[k], np.float64))
                    rows.append(
                        {
                            "stature": f,
                            "clip": gt.name,
                            "scene": kind,
                            "init": init,
                            "estimated_stature": est.stature,
                            "bone_err_mean": float(rel.mean()),
                            "bone_err_max": float(rel.max()),
                            "mean_shape_bone_err_mean": float(np.abs(L_mean / L_true - 1).mean()),
                            "reason": est.reason,
                            "depth_factor": est.depth_factor,
                            "floor": est.floor,
                            "parallax": est.parallax,
                            "floor_y": fy,
                            "bone_err_mean_2d": float(rel2d.mean()),
                            "true_depth_factor": init_depth_error(gt, scene, s_in, body),
                        }
                    )
                    note = f"; floor: {est.floor}" if est.floor else ""
                    print(f"x{f:g} {gt.name} {kind} {init}: estimated x{est.stature:.3f}, bone error mean "
                          f"{100 * rel.mean():.1f} % max {100 * rel.max():.1f} %{note}", flush=True)
    out = {"rows": rows, "groups": {}, "seconds": time.perf_counter() - t0}
    print(f"\n{'subject':<8} {'method':<10} {'wa_mpjpe':>9} {'mpjae':>7} {'fs':>7}")
    for key, d in per.items():
        grp = {m: {k: float(aggregate(v)) for k, v in mm.items()} for m, mm in d.items()}
        sub = [r for r in rows if f"x{r['stature']:g}" == key]
        grp["bone_err_mean"] = float(np.mean([r["bone_err_mean"] for r in sub]))
        grp["bone_err_max"] = float(np.max([r["bone_err_max"] for r in sub]))
        grp["worst_task_bone_err_mean"] = float(np.max([r["bone_err_mean"] for r in sub]))
        if "estimated" in grp and "true" in grp:
            grp["wa_mpjpe_estimated_over_true"] = grp["estimated"]["wa_mpjpe"] / grp["true"]["wa_mpjpe"]
        out["groups"][key] = grp
        for m in [m for m in ("mean", "true", "estimated") if m in grp]:
            print(f"{key:<8} {m:<10} {grp[m]['wa_mpjpe']:9.2f} {grp[m]['mpjae']:7.3f} {grp[m]['fs']:7.2f}")
        print(f"{key:<8} bone lengths: mean error {100 * grp['bone_err_mean']:.2f} % (worst task "
              f"{100 * grp['worst_task_bone_err_mean']:.2f} %), worst bone of any task "
              f"{100 * grp['bone_err_max']:.2f} %"
              + (f"; WA-MPJPE estimated / true {grp['wa_mpjpe_estimated_over_true']:.3f}"
                                                     if "wa_mpjpe_estimated_over_true" in grp else ""))
    worst = max(r["bone_err_mean"] for r in rows)
    print(f"worst task's mean bone error {100 * worst:.2f} % (target 3 %)")
    if a.floor == "on" or a.parallax == "on":  # tasks the evidence moved, against the 2D estimate (±0.1 %: none)
        d = np.array([r["bone_err_mean"] - r["bone_err_mean_2d"] for r in rows])
        out["floor_worse_better"] = [int((d > 1e-3).sum()), int((d < -1e-3).sum())]
        what = f"floor evidence (ground {a.floor_ground})" if a.floor == "on" else "parallax evidence"
        print(f"{what}: worse / better than the 2D estimate "
              f"{int((d > 1e-3).sum())} / {int((d < -1e-3).sum())} of {len(d)} tasks; 2D estimate's mean / worst "
              f"{100 * np.mean([r['bone_err_mean_2d'] for r in rows]):.2f} / "
              f"{100 * max(r['bone_err_mean_2d'] for r in rows):.2f} %")
    out["machine"] = {"loadavg": os.getloadavg(), "cpus": os.cpu_count(), "torch": torch.__version__, "threads": 1}
    print(f"machine: {out['machine']}")
    if a.json:
        from htd_refine.io.atomic import save_json

        save_json(a.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
