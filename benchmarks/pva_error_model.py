"""Issue 27, round 6: fit the shipped PVA-Net's post-hoc error model on training clips, check it on held-out ones.

    PYTHONPATH=src python benchmarks/pva_error_model.py [--mocap ../shared/data/mocap] [--fit-subsets deepmimic ase]
        [--fit-clips 30] [--draws 1] [--held-draws 3] [--write src/htd_refine/cues/weights/pva_keypoint_errors.json]
        [--plot docs/images/pva_error_model.png] [--json OUT.json]

Fit data: PVA-Net *training* clips (``--fit-subsets``, not CMU 131, not Bandai-Namco: those are the benchmarks'
test clips), the central ``--max-frames`` of each, filmed as in training without augmentation
(:func:`htd_refine.bench.pva_data.film_clip`, the model's IK recipe) under the five training camera regimes.
Held out: CMU 131 × every regime (``orbit`` included), ``--held-draws`` each. The shipped model runs on each whole
film (:func:`htd_refine.cues.predict.predict_from_keypoints`); the error per joint-frame and axis is cue − truth
(camera frame); the features are :func:`htd_refine.cues.error_model.error_features` of the cue, the init's camera
joints, the camera the init carries and the detections' confidence. Printed: the fitted parameters, the held-out
coverage and the error quantiles by predicted scale (``pva_calibration.py``'s), per regime, and the rank correlation
with |e| of the calibrated weight against round 5's consistency weight.
"""
from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def collect(pool, regimes, draws: int, seed: int) -> dict:
    """``{"vel"|"acc": {"err" (N,3), "joint", "regime", "clip", "init", "cons" (N,), term: (N,)}}`` of the shipped
    model on every (clip, regime, draw) film of ``pool``."""
    from htd_refine.bench.pva_data import WindowConfig, film_clip
    from htd_refine.cues.acc_trust import consistency_weight
    from htd_refine.cues.error_model import TERMS, error_features
    from htd_refine.cues.predict import predict_from_keypoints

    cfg = WindowConfig(augment=False)
    keys = ("err", "joint", "regime", "clip", "init", "cons") + TERMS
    out = {k: {n: [] for n in keys} for k in ("vel", "acc")}
    for ci, g in enumerate(pool):
        for ri, regime in enumerate(regimes):
            for d in range(draws):
                film = film_clip(g, np.random.default_rng([seed, ci, ri, d]), cfg, kind=regime)
                cues = predict_from_keypoints(film["kp_px"], film["kp_conf"], film["K"], g.fps,
                                              init_joints_cam=film["init_cam"], R_w2c=film["R_est"],
                                              t_w2c=film["t_est"])
                T = film["frames"]
                feats = error_features(cues.vel, cues.acc, g.fps, film["init_cam"], film["R_est"], film["t_est"],
                                       film["kp_conf"])
                cons = consistency_weight(cues.vel, cues.acc, g.fps)
                rows = {"vel": slice(1, T - 1), "acc": slice(1, T - 1)}  # frames where both are defined
                for k in ("vel", "acc"):
                    e = (getattr(cues, k) - film[k])[rows[k]]
                    ok = np.isfinite(e).all(-1)
                    o = out[k]
                    o["err"].append(e[ok])
                    o["joint"].append(np.broadcast_to(np.arange(17)[None], ok.shape)[ok])
                    o["regime"].append(np.full(int(ok.sum()), regime))
                    o["clip"].append(np.full(int(ok.sum()), ci))
                    o["init"].append(np.full(int(ok.sum()), film["init_model"]))
                    o["cons"].append(cons[rows[k]][ok])
                    for t in TERMS:
                        o[t].append(feats[k][t][rows[k]][ok])
    return {k: {n: np.concatenate(v[n]) for n in keys} for k, v in out.items()}


def held_summary(data: dict, params: dict, regimes) -> dict:
    """Calibration figures (``pva_calibration.calibration``) of the calibrated Student-t scale on ``data``, pooled
    and per regime, plus the rank correlations of each weight with the joint-frame's error norm."""
    import pva_calibration as pc
    from scipy.stats import spearmanr

    from htd_refine.cues.error_model import TERMS, scale

    res = {}
    for k in ("vel", "acc"):
        d, p = data[k], params[k]
        s = scale({t: d[t] for t in TERMS}, p, d["joint"])
        flat_e = d["err"].ravel()
        flat_s = np.repeat(s, 3)
        r = pc.calibration(flat_e, flat_s, p["nu"])
        reg3 = np.repeat(d["regime"], 3)
        r["by_regime"] = {g: pc.calibration(flat_e[reg3 == g], flat_s[reg3 == g], p["nu"])["coverage"]
                          for g in regimes if (reg3 == g).any()}
        ini3 = np.repeat(d["init"], 3)
        r["by_init"] = {g: pc.calibration(flat_e[ini3 == g], flat_s[ini3 == g], p["nu"])["coverage"]
                        for g in sorted(set(d["init"].tolist()))}
        en = np.linalg.norm(d["err"], axis=-1)
        r["spearman_norm"] = {"calibrated_scale": float(spearmanr(s, en).statistic),
                              "consistency_weight": float(spearmanr(-d["cons"], en).statistic)}
        res[k] = r
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--fit-subsets", nargs="+", default=["deepmimic", "ase"])
    ap.add_argument("--fit-clips", type=int, default=30, help="clips per fit subset (spread over the sorted list)")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--draws", type=int, default=1)
    ap.add_argument("--held-draws", type=int, default=3)
    ap.add_argument("--write", default=None, help="a JSON file for the fitted parameters")
    ap.add_argument("--plot", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    import pva_calibration as pc
    from pva_camera_regimes import crop_clip

    from htd_refine.bench.gt_cache import load_gt_pool
    from htd_refine.bench.scenes import CAMERA_REGIMES, TRAIN_REGIMES
    from htd_refine.commands.train_pva import retarget_config
    from htd_refine.cues.error_model import TERMS, fit_error_model
    from htd_refine.cues.predict import _load, resolve_model_path

    path = resolve_model_path(None)
    _, extra = _load(path, "cpu")
    rcfg = retarget_config(argparse.Namespace(), extra)
    for s in [*args.fit_subsets, "cmu_131_bvh"]:
        if not os.path.isdir(os.path.join(args.mocap, s)):
            print(f"{args.mocap}: needs the {s} folder", file=sys.stderr)
            return 2
    t0 = time.perf_counter()
    fit_pool = [crop_clip(g, args.max_frames, "center") for g in
                load_gt_pool(args.mocap, args.fit_subsets, args.fit_clips, cfg=rcfg, progress=False, cached_only=True)]
    held_pool = [crop_clip(g, args.max_frames, "center") for g in
                 load_gt_pool(args.mocap, ["cmu_131_bvh"], None, cfg=rcfg, progress=False, cached_only=True)]
    fit_data = collect(fit_pool, TRAIN_REGIMES, args.draws, 11)
    held = collect(held_pool, CAMERA_REGIMES, args.held_draws, 7)
    t_collect = time.perf_counter() - t0
    params = {}
    for k in ("vel", "acc"):
        d = fit_data[k]
        p = fit_error_model(d["err"], d["joint"], {t: d[t] for t in TERMS})
        p["mag_ref"] = [float(np.median(d["mag"][d["joint"] == j])) for j in range(17)]
        params[k] = p
    command = "python benchmarks/pva_error_model.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    machine = (f"{platform.machine()} {os.cpu_count()} CPU cores, torch {torch.__version__}, 1 thread, "
               f"load {os.getloadavg()[0]:.1f}")
    nfit = sum(g.num_frames for g in fit_pool)
    print(f"`{command}`\n{machine}\nfit: {len(fit_pool)} clips of {'/'.join(args.fit_subsets)}, {nfit} frames x "
          f"{len(TRAIN_REGIMES)} regimes x {args.draws} draws; held out: {len(held_pool)} CMU 131 clips x "
          f"{len(CAMERA_REGIMES)} regimes x {args.held_draws} draws; data {t_collect:.0f} s, fit "
          f"{time.perf_counter() - t0 - t_collect:.0f} s")
    for k in ("vel", "acc"):
        p = params[k]
        print(f"{k}: nu {p['nu']:.2f}, c_j {min(p['c']):.4g}-{max(p['c']):.4g}, "
              + ", ".join(f"k_{t} {v:.4g}" for t, v in p["k"].items()) + f" (n {p['n']})")
    res = held_summary(held, params, CAMERA_REGIMES)
    fit_res = held_summary(fit_data, params, TRAIN_REGIMES)
    pc.print_summary(res, "held out: CMU 131, every regime (orbit included)")
    for k in ("vel", "acc"):
        print(f"{k} by init, held out: " + "; ".join(f"{g} 0.50->{c[0.5]:.3f} 0.90->{c[0.9]:.3f}"
                                                    for g, c in res[k]["by_init"].items()))
        print(f"{k}: Spearman with the error norm, held out: {res[k]['spearman_norm']}; on the fit data: "
              f"{fit_res[k]['spearman_norm']}; fit-data coverage at 0.5/0.9: {fit_res[k]['coverage'][0.5]:.3f}/"
              f"{fit_res[k]['coverage'][0.9]:.3f}")
    if args.write:
        from htd_refine.io.atomic import save_json

        save_json(args.write, {"model": os.path.basename(str(path)), "command": command, "machine": machine,
                               "fit": {"subsets": args.fit_subsets, "clips": len(fit_pool), "frames": nfit,
                                       "regimes": list(TRAIN_REGIMES), "draws": args.draws},
                               "vel": params["vel"], "acc": params["acc"]})
    if args.plot:
        pc.plot(res, args.plot, f"shipped PVA-Net, post-hoc error model fitted on {'/'.join(args.fit_subsets)}; "
                f"held out: CMU 131 x {len(CAMERA_REGIMES)} regimes x {args.held_draws} draws")
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, {"command": command, "machine": machine, "params": params,
                              "held": pc._jsonable(res), "fit": pc._jsonable(fit_res)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
