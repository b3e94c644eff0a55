"""Issue 27: is PVA-Net's predicted uncertainty calibrated on held-out clips?

    PYTHONPATH=src python benchmarks/pva_calibration.py --model MODEL.pt [--mocap ../shared/data/mocap]
        [--draws 2] [--plot docs/images/pva_calibration.png] [--json OUT.json]

Held-out data: the CMU 131 clips (no PVA-Net saw them), filmed as in training without augmentation
(:func:`htd_refine.bench.pva_data.film_clip`, the model's IK recipe) under every camera regime of
:data:`htd_refine.bench.scenes.CAMERA_REGIMES` (the held-out ``orbit`` included), ``--draws`` times each;
PVA-Net runs on the whole clip through :func:`htd_refine.cues.predict.predict_from_keypoints` with the
camera the simulated initialization carries. Per joint-frame and axis, error ``e`` = cue − truth
(camera frame) and predicted std ``σ``.

Printed and plotted:

* **coverage**: for nominal probabilities p, the share of |e| ≤ z_p·σ (z_p the Gaussian two-sided
  quantile) — calibrated means the curve lies on the diagonal;
* **error quantiles by predicted σ**: joint-frames binned by σ (deciles); in each bin the median and
  90th percentile of |e| against those the prediction implies (0.674 σ and 1.645 σ);
* the rank correlation of σ with |e| (does a low weight fall where the error is large?).
"""
from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

P_NOMINAL = (0.2, 0.4, 0.5, 0.6, 0.8, 0.9, 0.95, 0.99)


def collect(model: str, mocap: str, draws: int, regimes) -> dict:
    """Per joint-frame-axis errors, predicted scales and camera-induced shares of ``model`` on CMU 131, flat
    arrays with their regime, clip index and joint (``{"vel": {...}, "acc": {...}}``)."""
    from htd_refine.bench.gt_cache import load_gt_pool
    from htd_refine.bench.pva_data import WindowConfig, film_clip
    from htd_refine.commands.train_pva import retarget_config
    from htd_refine.cues.calibration import camera_centre_rates, camera_rotation_rates
    from htd_refine.cues.features import camera_induced_dynamics
    from htd_refine.cues.predict import _load, predict_from_keypoints, resolve_model_path

    path = resolve_model_path(None if model == "shipped" else model)
    net, extra = _load(path, "cpu")
    if not getattr(net.config, "uncertainty", False):
        raise SystemExit(f"{path}: this model has no uncertainty heads")
    rcfg = retarget_config(argparse.Namespace(), extra)
    pool = load_gt_pool(mocap, ["cmu_131_bvh"], None, cfg=rcfg, progress=False)
    cfg = WindowConfig(augment=False, camera_stream=True)
    keys = ("err", "std", "ind", "rate", "centre", "regime", "clip", "joint")
    out = {k: {n: [] for n in keys} for k in ("vel", "acc")}
    for ci, g in enumerate(pool):
        for ri, regime in enumerate(regimes):
            for d in range(draws):
                film = film_clip(g, np.random.default_rng([7, ci, ri, d]), cfg, kind=regime)
                cues, std = predict_from_keypoints(film["kp_px"], film["kp_conf"], film["K"], g.fps, model_path=path,
                                                   init_joints_cam=film["init_cam"], R_w2c=film["R_est"],
                                                   t_w2c=film["t_est"], return_std=True)
                T = film["frames"]
                cam = [np.asarray(film[n], np.float64) for n in ("init_cam", "R_est", "t_est")]
                ind = dict(zip(("vel", "acc"), camera_induced_dynamics(*cam, g.fps)))
                rate = dict(zip(("vel", "acc"), camera_rotation_rates(cam[1], g.fps)))  # |ω|, |α| per frame
                centre = dict(zip(("vel", "acc"), camera_centre_rates(cam[1], cam[2], g.fps)))  # |Ċ|, |C̈|
                truth = {"vel": film.get("vel_cam", film["vel"]), "acc": film.get("acc_cam", film["acc"])}
                rows = {"vel": slice(1, T), "acc": slice(1, T - 1)}
                for k in ("vel", "acc"):
                    e = (getattr(cues, k) - truth[k])[rows[k]]
                    s = std[f"{k}_std"][rows[k]]
                    ok = np.isfinite(e) & np.isfinite(s)
                    o = out[k]
                    o["err"].append(e[ok])
                    o["std"].append(s[ok])
                    o["ind"].append(ind[k][rows[k]][ok])
                    o["rate"].append(np.broadcast_to(rate[k][rows[k]][:, None, None], e.shape)[ok])
                    o["centre"].append(np.broadcast_to(centre[k][rows[k]][:, None, None], e.shape)[ok])
                    o["joint"].append(np.broadcast_to(np.arange(17)[None, :, None], e.shape)[ok])
                    o["regime"].append(np.full(int(ok.sum()), regime))
                    o["clip"].append(np.full(int(ok.sum()), ci))
    res = {k: {n: np.concatenate(v[n]) for n in keys} for k, v in out.items()}
    return res | {"_path": str(path), "_nu": {k: (extra.get("calibration") or {}).get(k, {}).get("nu")
                                             for k in ("vel", "acc")}}


def calibration(err: np.ndarray, std: np.ndarray, nu=None) -> dict:
    """Coverage, σ-decile quantiles and rank correlation; ``nu`` None: Gaussian ``std``, else Student-t scale."""
    from scipy.stats import norm, spearmanr

    from htd_refine.cues.calibration import t_quantile

    q = (lambda p: norm.ppf(0.5 + p / 2)) if nu is None else (lambda p: t_quantile(p, nu))
    a = np.abs(err)
    z = a / np.maximum(std, 1e-9)
    cover = {p: float(np.mean(z <= q(p))) for p in P_NOMINAL}
    edges = np.quantile(std, np.linspace(0, 1, 11))
    bins = []
    for i in range(10):
        m = (std >= edges[i]) & (std <= edges[i + 1])
        if m.sum() < 10:
            continue
        s = float(np.median(std[m]))
        bins.append({"std": s, "pred_median": q(0.5) * s, "actual_median": float(np.median(a[m])),
                     "pred_p90": q(0.9) * s, "actual_p90": float(np.quantile(a[m], 0.9)), "n": int(m.sum())})
    rho = float(spearmanr(std, a).statistic)
    return {"coverage": cover, "bins": bins, "spearman": rho, "n": int(a.size)}


def fit_and_write(data: dict, model: str, out: str, fit_clips, fit_regimes, use_rate: bool = True) -> dict:
    """Fit :func:`htd_refine.cues.calibration.fit_calibration` on (fit_clips × fit_regimes) and write ``model``
    with ``extra['calibration']`` to ``out``; returns the calibration."""
    import torch

    from htd_refine.cues.calibration import calibrated_scale, t_variance_factor
    from htd_refine.cues.calibration import fit_calibration as fit
    from htd_refine.cues.predict import resolve_model_path
    from htd_refine.io.atomic import atomic_path

    cal = {}
    for k in ("vel", "acc"):
        d = data[k]
        m = np.isin(d["clip"], fit_clips) & np.isin(d["regime"], fit_regimes)
        p = fit(d["err"][m], d["std"][m], d["ind"][m], rate=d["rate"][m] if use_rate else None,
                centre=d["centre"][m] if use_rate else None)
        tri = m & (d["regime"] == "tripod")
        var = calibrated_scale(d["std"][tri][:, None], d["ind"][tri][:, None], p, d["rate"][tri], d["centre"][tri]
                               )[:, 0] ** 2 * t_variance_factor(p["nu"])
        p["ref"] = [float(np.median(var[d["joint"][tri] == j])) for j in range(17)]
        p["fit_on"] = {"clips": [int(c) for c in fit_clips], "regimes": list(fit_regimes)}
        cal[k] = p
    path = resolve_model_path(None if model == "shipped" else model)
    payload = torch.load(path, map_location="cpu", weights_only=True)
    payload["extra"] = {**payload.get("extra", {}), "calibration": cal}
    with atomic_path(out) as tmp:
        torch.save(payload, tmp)
    return cal


def apply_calibration(data: dict, cal: dict) -> dict:
    """``data`` with its raw std replaced by the calibrated Student-t scale (what the written model predicts)."""
    from htd_refine.cues.calibration import calibrated_scale

    return {k: {**data[k], "std": calibrated_scale(data[k]["std"][:, None], data[k]["ind"][:, None], cal[k],
                                                   data[k]["rate"], data[k]["centre"])[:, 0]} for k in ("vel", "acc")}


def plot(res: dict, path: str, title: str, raw: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for k, c, unit in (("vel", "C0", "m/s"), ("acc", "C3", "m/s²")):
        r = res[k]
        p = list(r["coverage"])
        ax[0].plot(p, [r["coverage"][q] for q in p], "o-", color=c, label=f"{k} (ρ = {r['spearman']:.2f})")
        if raw is not None:
            ax[0].plot(p, [raw[k]["coverage"][q] for q in p], "x--", color=c, alpha=0.5, label=f"{k}, raw heads")
        axi = ax[1] if k == "vel" else ax[2]
        s = [b["std"] for b in r["bins"]]
        axi.plot(
            [b["pred_median"] for b in r["bins"]],
            [b["actual_median"] for b in r["bins"]],
            "o-",
            color=c,
            label="median |e|",
        )
        axi.plot(
            [b["pred_p90"] for b in r["bins"]],
            [b["actual_p90"] for b in r["bins"]],
            "s--",
            color=c,
            alpha=0.6,
            label="90th pct |e|",
        )
        lim = max(max(b["actual_p90"] for b in r["bins"]), max(b["pred_p90"] for b in r["bins"])) * 1.05
        axi.plot([0, lim], [0, lim], "k:", lw=1)
        axi.set_xlabel(f"predicted |e| quantile ({unit})")
        axi.set_ylabel(f"actual |e| quantile ({unit})")
        axi.set_title(f"{k}: deciles of predicted σ ({len(s)} bins)")
        axi.legend(fontsize=8)
    ax[0].plot([0, 1], [0, 1], "k:", lw=1)
    ax[0].set_xlabel("nominal probability (the predicted distribution)")
    ax[0].set_ylabel("observed share |e| ≤ z·σ")
    ax[0].set_title("coverage")
    ax[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)


def summarize(data: dict, regimes, nu: dict, mask: dict | None = None) -> dict:
    """Calibration figures per kind (pooled and per regime) over the joint-frames in ``mask`` (all if None)."""
    res = {}
    for k in ("vel", "acc"):
        d = data[k]
        m = np.ones(len(d["err"]), bool) if mask is None else mask[k]
        res[k] = calibration(d["err"][m], d["std"][m], nu.get(k))
        res[k]["by_regime"] = {g: calibration(d["err"][m & (d["regime"] == g)], d["std"][m & (d["regime"] == g)],
                                              nu.get(k))["coverage"] for g in regimes if (m & (d["regime"] == g)).any()}
    return res


def print_summary(res: dict, title: str) -> None:
    print(f"\n## {title}")
    for k in ("vel", "acc"):
        r = res[k]
        print(f"{k}: {r['n']} joint-frame-axes; Spearman(σ, |e|) = {r['spearman']:.3f}")
        print("  coverage (nominal -> observed): " + ", ".join(f"{p:.2f}->{v:.3f}" for p, v in r["coverage"].items()))
        for g, c in r["by_regime"].items():
            print(f"    {g:16s} 0.50->{c[0.5]:.3f} 0.90->{c[0.9]:.3f}")
        for b in r["bins"]:
            print(
                f"  σ {b['std']:.3f}: median |e| predicted {b['pred_median']:.3f} actual {b['actual_median']:.3f}; "
                f"p90 predicted {b['pred_p90']:.3f} actual {b['actual_p90']:.3f} (n {b['n']})"
            )


def _jsonable(res: dict) -> dict:
    return {k: {**r, "coverage": {str(p): v for p, v in r["coverage"].items()},
                "by_regime": {g: {str(p): v for p, v in c.items()} for g, c in r["by_regime"].items()}}
            for k, r in res.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--draws", type=int, default=2)
    ap.add_argument("--regimes", default="all")
    ap.add_argument("--plot", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--fit", default=None, metavar="OUT.pt",
                    help="fit the post-hoc calibration (htd_refine.cues.calibration) on CMU 131_01/02 under the "
                         "training regimes, write the model with it to OUT.pt and report on the rest (131_03, orbit)")
    ap.add_argument("--no-rate", action="store_true",
                    help="fit round 2's calibration (no camera rotation / centre rate terms; htd_refine.cues."
                         "calibration)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.scenes import CAMERA_REGIMES, TRAIN_REGIMES

    if not os.path.isdir(os.path.join(args.mocap, "cmu_131_bvh")):
        print(f"{args.mocap}: needs the cmu_131_bvh folder", file=sys.stderr)
        return 2
    regimes = list(CAMERA_REGIMES) if args.regimes == "all" else args.regimes.split(",")
    data = collect(args.model, args.mocap, args.draws, regimes)
    command = "python benchmarks/pva_calibration.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    machine = (f"{platform.machine()} {os.cpu_count()} CPU cores, torch {torch.__version__}, 1 thread, "
               f"load {os.getloadavg()[0]:.1f}")
    print(f"`{command}`\n{machine}")
    out = {"command": command, "machine": machine, "model": data["_path"]}
    nu = {k: v for k, v in data["_nu"].items() if v}
    title, raw = "held-out CMU 131", None
    if args.fit:
        fit_clips, fit_regimes = (0, 1), [r for r in TRAIN_REGIMES if r in regimes]
        held = {k: ~(np.isin(data[k]["clip"], fit_clips) & np.isin(data[k]["regime"], fit_regimes))
                for k in ("vel", "acc")}
        raw = summarize(data, regimes, {}, held)
        print_summary(raw, "raw heads (Gaussian), held out of the fit: 131_03 every regime, orbit every clip")
        cal = fit_and_write(data, args.model, args.fit, fit_clips, fit_regimes, use_rate=not args.no_rate)
        for k in ("vel", "acc"):
            print(f"{k} calibration: " + ", ".join(f"{n} {cal[k][n]:.4g}" for n in ("a", "b", "c", "e", "f", "nu")
                                                    if n in cal[k]))
        data = {**data, **apply_calibration(data, cal)}
        nu = {k: cal[k]["nu"] for k in ("vel", "acc")}
        res = summarize(data, regimes, nu, held)
        title = "calibrated (Student-t), held out of the fit: 131_03 every regime, orbit every clip"
        out |= {"raw": _jsonable(raw), "calibration": cal, "written": args.fit}
    else:
        res = summarize(data, regimes, nu)
    print_summary(res, title)
    out |= _jsonable(res)
    if args.plot:
        plot(res, args.plot, f"PVA-Net uncertainty, {title}; regimes {', '.join(regimes)}, {args.draws} draws",
             raw=raw)
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
