"""Issue 27, round 5: where PVA-Net's acceleration cue hurts, what the input shows there, and acc weights tried.

    PYTHONPATH=src python benchmarks/pva_acc_diag.py --seeds 0 1 --inits gvhmr --rules adaptive,consist \
        [--regimes all] [--json OUT.json] [--kp-cache CACHE.json]

The regime table's tasks (``pva_camera_regimes.py``: CMU 131 x 3 clips of 150 frames, exact camera, LM 300, the
shipped model's own cues), but the cues are predicted once per task with no gate, and every acc-weight *rule*
(:data:`RULES`) is applied to the same raw cues; keypoints only runs once per task (``--kp-cache`` keeps it
across runs). Per task it prints the cue's acceleration error against the truth (camera frame, COCO-17), the
init's, the camera share and the input-side signals a rule may use:

* ``incons``: the cue's own vel/acc disagreement, RMS of ``A_t − (V_{t+1} − V_t)·fps`` (a network that knows
  the motion predicts both of one motion);
* ``img``: the disagreement of the cue's acceleration with the keypoints' smoothed second difference, through
  the camera's projection at the init's joints (m/s² at the person).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _acc(x: np.ndarray, fps: float) -> np.ndarray:
    a = np.full_like(x, np.nan)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) * fps**2
    return a


def rms(x) -> float:
    x = np.asarray(x, np.float64)
    ok = np.isfinite(x).all(-1)
    return float(np.sqrt(np.mean(np.sum(x[ok] ** 2, -1)))) if ok.any() else float("nan")


def signals(raw, X, cam, seq, fps) -> dict:
    """Input-side per joint-frame signals (T,17) of the raw cue (see the module doc)."""
    from htd_refine.cues.acc_trust import image_acc_residual, vel_acc_inconsistency

    Vc = np.zeros_like(X)
    Vc[1:-1] = (X[2:] - X[:-2]) * fps / 2
    return {"incons": vel_acc_inconsistency(raw.vel, raw.acc, fps),
            "img_cue": image_acc_residual(seq.kp2d, seq.kp2d_conf, seq.K, X, Vc, raw.acc, fps),
            "img_init": image_acc_residual(seq.kp2d, seq.kp2d_conf, seq.K, X, Vc, _acc(X, fps), fps)}


def rule_cues(rule: str, raw, X, cam, seq, fps, sig):
    """The cues one acc-weight rule gives: a gate's name (htd_refine.cues.gate), "calibrated-acc" ("calibrated" on
    ``acc_conf`` only), "adaptive" (round 4's gate), "off" (none), "incons:C" (adaptive x
    a per joint-frame 1/(1 + (incons/C)²)), "pow:P" (adaptive's acc weight to the power P for a smooth init)."""
    from htd_refine.cues.gate import gate_cues

    if rule == "off":
        return raw
    if rule in ("consistent", "calibrated", "camera", "full-share", "all"):  # a gate of htd_refine.cues.gate as it is
        return gate_cues(raw, rule, X, *cam, fps, kp2d=seq.kp2d, kp2d_conf=seq.kp2d_conf, K=seq.K)
    if rule == "calibrated-acc":  # round 6's error model on the acceleration cue only (vel_conf as "consistent")
        c = gate_cues(raw, "calibrated", X, *cam, fps, kp2d=seq.kp2d, kp2d_conf=seq.kp2d_conf, K=seq.K)
        return c.replace(vel_conf=raw.vel_conf)
    name, _, par = rule.partition(":")
    if name == "calibrated-no":  # the ablation of one error-model term (its k set to 0), e.g. "calibrated-no:mag"
        import htd_refine.cues.error_model as em

        keep = em.shipped_params
        p = keep()
        em.shipped_params = lambda: {k: {**v, "k": {**v["k"], par: 0.0}} for k, v in p.items()}
        try:
            return gate_cues(raw, "calibrated", X, *cam, fps, kp2d=seq.kp2d, kp2d_conf=seq.kp2d_conf, K=seq.K)
        finally:
            em.shipped_params = keep
    base = gate_cues(raw, "adaptive", X, *cam, fps, kp2d=seq.kp2d, kp2d_conf=seq.kp2d_conf, K=seq.K)
    if name == "adaptive":
        return base
    ac = np.ones((raw.num_frames, 17), np.float32) if base.acc_conf is None else np.asarray(base.acc_conf)
    if name in ("incons", "both"):
        x = np.nan_to_num(sig["incons"], nan=0.0)
        m = 1.0 / (1.0 + (x / float(par)) ** 2)
        if name == "both":
            info = base.meta["gate"]
            g = float(info.get("acc_gate", 1.0))
            if info.get("init_roughness", 0.0) <= 50.0 and g < 1.0:
                m = m * g
    elif name == "pow":
        info = base.meta["gate"]
        g = float(info.get("acc_gate", 1.0))
        smooth = info.get("init_roughness", 0.0) <= 50.0
        m = np.full(ac.shape, g ** (float(par) - 1.0) if (smooth and g < 1.0) else 1.0)
    else:
        raise SystemExit(f"unknown rule {rule}")
    return base.replace(acc_conf=(ac * m).astype(np.float32))


def run(args) -> dict:
    import torch

    torch.set_num_threads(1)
    import pva_camera_regimes as pcr

    from htd_refine.bench.cues_sim import simulate_cues
    from htd_refine.bench.feet import feet_per_frame
    from htd_refine.bench.init_variants import register_init_variants
    from htd_refine.bench.methods import METHOD, MethodContext, fk
    from htd_refine.bench.runner import BenchConfig, make_tasks, prepare_clips
    from htd_refine.bench.scenes import CAMERA_REGIMES
    from htd_refine.bench.task import _gt_dict, make_scene_for, refine_camera, rng_for, simulate_init
    from htd_refine.conventions import world_to_camera
    from htd_refine.cues.predict import init_joints_from_sequence, predict_cues
    from htd_refine.metrics import aggregate, evaluate_motion

    regimes = list(CAMERA_REGIMES) if args.regimes == "all" else args.regimes.split(",")
    inits = register_init_variants(args.inits.split(","))
    rules = args.rules.split(",")
    pool_args = argparse.Namespace(mocap=args.mocap, subsets=args.subsets, max_clips=3,
                                   cached_only=args.cached_only, min_frames=150, clips=args.clips)
    test = [pcr.crop_clip(g, 150, "center") for g in pcr.test_pool(pool_args)]
    kp_cache = {}
    if args.kp_cache and os.path.exists(args.kp_cache):
        with open(args.kp_cache) as f:
            kp_cache = json.load(f)
    rows = []
    for seed in args.seeds:
        cfg = BenchConfig(scenes=tuple(regimes), camera_sources=("exact",), inits=tuple(inits),
                          methods=["init", "htd_wo_vel_acc", "htd_refine"], ablation_inits=None,
                          ablation_scenes=None, seed=seed, iters=300, solver="lm", max_frames=150, cues="pva",
                          cue_gate="off", workers=1, progress=False)
        clips = prepare_clips(test, cfg.max_frames, cfg.min_frames)
        from htd_refine.body.skeleton import SkeletonBody

        body = SkeletonBody(family=clips[0].family)
        for task in make_tasks(clips, cfg, {}, None, body, False):
            t0 = time.perf_counter()
            gt, kind, init, clip = task.gt, task.scene, task.init, task.clip
            scene = make_scene_for(gt, kind, seed, clip)
            init_seq = simulate_init(gt, scene, init, seed, clip, body, "exact")
            sim, _ = simulate_cues(gt, scene, rng_for(seed, clip, kind, None, "cues"))
            seq = init_seq.replace(kp2d=sim.kp2d, kp2d_conf=sim.kp2d_conf)
            camera = refine_camera(seq)
            raw = predict_cues(seq, None, camera=camera, gate="off")
            if args.weights_only:  # the sequence mean of the consistency weight (gate "consistent" snaps >= 0.98)
                from htd_refine.cues.acc_trust import consistency_weight

                w = float(consistency_weight(raw.vel, raw.acc, gt.fps)[1:-1].mean())
                rows.append({"seed": seed, "clip": clip, "regime": kind, "init": init, "consistency_mean": w})
                print(json.dumps(rows[-1]), flush=True)
                continue
            Xi = init_joints_from_sequence(seq, None)
            X, cam = Xi, (np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64))
            if camera is not None:
                X = world_to_camera(np.einsum("tji,tnj->tni", cam[0], Xi - cam[1][:, None]), *camera)
                cam = tuple(np.asarray(a, np.float64) for a in camera)
            fps = gt.fps
            A_true = _acc(world_to_camera(gt.coco17, scene.R_w2c, scene.t_w2c), fps)
            A_init = _acc(X, fps)
            from htd_refine.cues.features import camera_induced_dynamics

            _, a_cam = camera_induced_dynamics(X, *cam, fps)
            sig = signals(raw, X, cam, seq, fps)
            err_cue = np.linalg.norm(raw.acc - A_true, axis=-1)
            err_init = np.linalg.norm(A_init - A_true, axis=-1)
            g = _gt_dict(gt, scene)
            j0, f0 = fk(body, init_seq)
            key = f"{seed}|{clip}|{kind}|{init}"
            row = {"seed": seed, "clip": clip, "regime": kind, "init": init,
                   "cue_acc_err": rms(raw.acc - A_true), "init_acc_err": rms(A_init - A_true),
                   "cam_acc": rms(a_cam[1:-1]), "true_acc": rms(A_true)}
            ok = np.isfinite(err_cue) & np.isfinite(sig["incons"])
            row["incons"] = float(np.sqrt(np.mean(sig["incons"][ok] ** 2)))
            row["corr_incons_err"] = float(np.corrcoef(sig["incons"][ok], err_cue[ok])[0, 1])
            row["cue_worse_share"] = float(np.mean(err_cue[ok] > err_init[ok]))
            if args.dump:
                os.makedirs(args.dump, exist_ok=True)
                np.savez_compressed(os.path.join(args.dump, key.replace("|", "_").replace("*", "x") + ".npz"),
                                    err_cue=err_cue, err_init=err_init, acam=np.linalg.norm(a_cam, axis=-1),
                                    conf=np.asarray(seq.kp2d_conf), **sig)
            res = {}

            def score(cues, mname, tag=None):
                ctx = MethodContext(body, seq, j0, f0, fps, cues, {}, cfg.iters, cfg.solver)
                out = METHOD[mname].run(METHOD[mname], ctx)
                ev = evaluate_motion(out.pred, g, fps=fps)
                pf = {k: np.asarray(ev.per_frame[k], np.float64) for k in ("mpjae", "fs")}
                pf.update(feet_per_frame(out.pred["joints_world"], out.pred["feet_world"], gt))
                perframe[tag or mname] = pf["mpjae"]
                return {k: float(aggregate([pf[k]])) for k in ("mpjae", "fs")}

            perframe = {}
            if key not in kp_cache or args.dump:
                kp_cache[key] = {"kp": score(raw, "htd_wo_vel_acc"), "init_m": score(raw, "init")}
            res.update(kp_cache[key])
            pfs = {}
            for rule in rules:
                c = rule_cues(rule, raw, X, cam, seq, fps, sig)
                w = 1.0 if c.acc_conf is None else float(np.mean(c.acc_conf))
                res[rule] = {**score(c, "htd_refine", "cur"), "w_acc": w}
                pfs[rule] = perframe.pop("cur")
            if args.dump:
                np.savez_compressed(os.path.join(args.dump, key.replace("|", "_").replace("*", "x") + "_pf.npz"),
                                    kp=perframe.get("htd_wo_vel_acc"),
                                    **{r.replace(":", "_").replace(".", "p"): v for r, v in pfs.items()})
            row.update(res)
            rows.append(row)
            print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}
                             | {"s": round(time.perf_counter() - t0, 1)}), flush=True)
            if args.kp_cache:
                from htd_refine.io.atomic import save_json

                save_json(args.kp_cache, kp_cache)
    return {"rows": rows, "rules": rules}


def table(out: dict) -> None:
    """The regime table of the rows (seed mean per (init, regime)) and the issue's checks per rule."""
    rows, rules = out["rows"], out["rules"]
    inits = list(dict.fromkeys(r["init"] for r in rows))
    regimes = list(dict.fromkeys(r["regime"] for r in rows))

    def mean(rr, m, k):
        return float(np.mean([r[m][k] for r in rr]))

    print("| init | regime | init | kp only | " + " | ".join(rules) + " |")
    print("|---|---|---|---|" + "---|" * len(rules))
    cells = {}
    for init in inits:
        for reg in regimes:
            rr = [r for r in rows if r["init"] == init and r["regime"] == reg]
            if not rr:
                continue
            cells[init, reg] = rr
            cols = [f"{mean(rr, m, 'mpjae'):.2f} / {mean(rr, m, 'fs'):.1f}" for m in ("init_m", "kp", *rules)]
            print(f"| {init} | {reg}{' (held out)' if reg == 'orbit' else ''} | " + " | ".join(cols) + " |")
    for u in rules:
        n_m = sum(mean(rr, u, "mpjae") <= mean(rr, "kp", "mpjae") for rr in cells.values())
        n_f = sum(mean(rr, u, "fs") <= mean(rr, "kp", "fs") for rr in cells.values())
        worst = max(((mean(rr, u, "mpjae") - mean(rr, "kp", "mpjae"), c) for c, rr in cells.items()))
        gv = [(reg, 1 - mean(rr, u, "mpjae") / mean(rr, "init_m", "mpjae")) for (i, reg), rr in cells.items()
              if i.startswith("gvhmr")]
        held = []
        for init in inits:
            tr = [mean(rr, u, "mpjae") for (i, reg), rr in cells.items() if i == init and reg != "orbit"]
            if (init, "orbit") in cells and tr:
                held.append(f"{init} x{mean(cells[init, 'orbit'], u, 'mpjae') / np.mean(tr):.2f}")
        print(f"- {u}: full <= kp only in {n_m}/{len(cells)} MPJAE, {n_f}/{len(cells)} FS cells (largest excess "
              f"{worst[0]:+.2f} at {worst[1][0]}/{worst[1][1]}); GVHMR-like below the init by "
              + ", ".join(f"{reg} {100 * x:.0f} %" for reg, x in gv) + "; held out orbit / trained: " + ", ".join(held))


def _seed_means(rr, m, k) -> list:
    """The per-seed means of rule ``m``'s metric ``k`` over the rows ``rr`` of one cell."""
    return [float(np.mean([r[m][k] for r in rr if r["seed"] == s])) for s in sorted({r["seed"] for r in rr})]


def noise_checks(out: dict, base: str) -> None:
    """Per rule, "beyond seed noise" (pva_camera_regimes.py's rule: the noise of a cell is the largest spread of its
    per-seed means among the rows compared): full <= kp only, and no cell worse than rule ``base``."""
    rows, rules = out["rows"], out["rules"]
    cells = {}
    for r in rows:
        cells.setdefault((r["init"], r["regime"]), []).append(r)

    def beyond(rr, a, b, k):  # b's seed mean above a's by more than the seed noise: (excess, noise)
        sa, sb = _seed_means(rr, a, k), _seed_means(rr, b, k)
        noise = max(max(sa) - min(sa), max(sb) - min(sb))
        return float(np.mean(sb) - np.mean(sa)), noise

    for u in rules:
        for k in ("mpjae", "fs"):
            vs_kp = [(c, *beyond(rr, "kp", u, k)) for c, rr in cells.items()]
            bad = [f"{c[0]}/{c[1]} {x:+.2f} (noise {n:.2f})" for c, x, n in vs_kp if x > n]
            print(f"- {u} {k}: above kp only beyond seed noise in {len(bad)}/{len(cells)} cells"
                  + (": " + "; ".join(bad) if bad else ""))
            if u != base and base in rules:
                vs_b = [(c, *beyond(rr, base, u, k)) for c, rr in cells.items()]
                worse = [f"{c[0]}/{c[1]} {x:+.3f} (noise {n:.3f})" for c, x, n in vs_b if x > n]
                above = sum(x > 0 for _, x, _ in vs_b)
                print(f"  vs {base}: above it in {above}/{len(cells)} cells, beyond seed noise in {len(worse)}"
                      + (": " + "; ".join(worse) if worse else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--inits", default="gvhmr")
    ap.add_argument("--regimes", default="all")
    ap.add_argument("--rules", default="adaptive")
    ap.add_argument("--json", default=None)
    ap.add_argument("--kp-cache", default=None)
    ap.add_argument("--subsets", nargs="+", default=["cmu_131_bvh"], help="as pva_camera_regimes.py")
    ap.add_argument("--cached-only", action="store_true", help="as pva_camera_regimes.py")
    ap.add_argument("--clips", nargs="+", default=None, help="as pva_camera_regimes.py")
    ap.add_argument("--weights-only", action="store_true", help="no refinement: each task's mean consistency weight")
    ap.add_argument("--dump", default=None, help="a folder: per task, the per joint-frame signals (npz)")
    ap.add_argument("--table", nargs="+", default=None, help="no runs: the table of earlier --json outputs")
    ap.add_argument("--base", default="consistent", help="with --table: the rule the others are checked against")
    args = ap.parse_args(argv)
    if args.table:
        out = {"rows": [], "rules": None}
        for p in args.table:
            with open(p) as f:
                d = json.load(f)
            out["rows"] += d["rows"]
            out["rules"] = [u for u in (out["rules"] or d["rules"]) if u in d["rules"]]  # the rules every file has
        table(out)
        noise_checks(out, args.base)
        return 0
    out = run(args)
    if args.weights_only:
        w = [r["consistency_mean"] for r in out["rows"]]
        print(f"consistency weight, sequence mean: min {min(w):.3f}, median {np.median(w):.3f}, max {max(w):.3f} "
              f"over {len(w)} tasks")
        return 0
    table(out)
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
