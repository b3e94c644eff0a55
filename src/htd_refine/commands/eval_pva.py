"""``htd-refine eval-pva --mocap DIR``: score PVA-Net cues on held-out motion capture.

Each validation clip (``cmu_131_bvh`` by default) is filmed by static and moving virtual
cameras and given detector-like 2D keypoints and a simulated HMR initialization exactly as in
training (:func:`htd_refine.bench.pva_data.film_clip`, without the bone/noise augmentation:
the noise is the calibrated ViTPose-L-on-EMDB level of :class:`htd_refine.bench.cues_sim.Kp2dNoise`).
PVA-Net then runs on the whole clip through :func:`htd_refine.cues.predict.predict_from_keypoints`
(the code path of ``predict-pva`` and ``refine``).

Metrics (paper supp. C): PCE@{0.10, 0.05, 0.01} of camera-space velocity and acceleration,
per component, with the model's stored reference range (0.1/99.9 percentiles of the
training GT); PCK@10/5 px and 2D ACCEL (px/frame²) of the refined keypoints against the GT
projection, and the same for the input detections (``"input"``). Keypoints count where the
GT projection is in front of the camera and inside the image.
"""
from __future__ import annotations

import sys

PAPER_EMDB = {"velocity": (98.2, 93.0, 68.2), "acceleration": (99.6, 98.4, 82.3),
              "kp_pvanet": (98.3, 88.8, 3.7), "kp_vitpose": (95.5, 78.8, 4.9)}
PAPER_RICH = {"velocity": (99.9, 98.7, 81.9), "acceleration": (100.0, 99.7, 89.1),
              "kp_pvanet": (97.0, 87.7, 0.9), "kp_vitpose": (91.1, 71.5, 2.0)}
TAUS = (0.10, 0.05, 0.01)


def add_arguments(p) -> None:
    p.add_argument("--mocap", required=True, metavar="DIR", help="mocap root")
    p.add_argument("--model", default=None, metavar="MODEL.pt", help="PVA-Net model (default: the shipped one)")
    p.add_argument("--subsets", nargs="+", default=["cmu_131_bvh"], metavar="NAME", help="validation folders")
    p.add_argument("--json", default=None, metavar="OUT", help="write the metrics as JSON")
    p.add_argument("--max-clips", type=int, default=None, metavar="N", help="at most N files per subset")
    p.add_argument("--repeats", type=int, default=3, help="camera/noise draws per clip and scene kind")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument("--cache-dir", default=None, help="ground-truth cache root")
    p.add_argument("--ik-iters", type=int, default=None, metavar="N",
                   help="retargeting IK iterations (default: the model's training recipe)")
    p.add_argument("--ik-smooth", type=float, default=None, metavar="W",
                   help="retargeting IK temporal weight (default: the model's training recipe)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--quiet", action="store_true")


def _in_image(uv, K, image_wh=None):
    import numpy as np

    ok = np.isfinite(uv).all(-1)
    if image_wh is not None:
        w, h = image_wh
    else:  # principal point at the image centre (phone intrinsics of the scenes)
        w, h = 2 * K[:, 0, 2][:, None], 2 * K[:, 1, 2][:, None]
    return ok & (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)


def _block(parts: list[dict], vr, ar, v_mean, a_mean) -> dict:
    """PCE, RMSE, PCK and ACCEL of the pooled ``parts`` (and the mean predictor's, as a baseline)."""
    import numpy as np

    from ..metrics import accel_2d, pce, pck

    cat = {k: [x for p in parts for x in p[k]] for k in parts[0]}
    vp, vg = np.concatenate(cat["vp"]), np.concatenate(cat["vg"])
    ap, ag = np.concatenate(cat["ap"]), np.concatenate(cat["ag"])
    pv, pa = pce(vp, vg, *vr, TAUS), pce(ap, ag, *ar, TAUS)
    bv = pce(np.broadcast_to(v_mean, vg.shape), vg, *vr, TAUS)
    ba = pce(np.broadcast_to(a_mean, ag.shape), ag, *ar, TAUS)

    def kpm(key):
        # per clip for ACCEL (second differences must not straddle clips), pooled for PCK
        pk = np.concatenate(cat[key])
        gk = np.concatenate(cat["kg"])
        mk = np.concatenate(cat["m"])
        acc2 = [accel_2d(p, g_, mask=m) for p, g_, m in zip(cat[key], cat["kg"], cat["m"])]
        n = [max(1, int(m[2:].sum())) for m in cat["m"]]
        return {
            "pck@10": pck(pk, gk, 10.0, mask=mk),
            "pck@5": pck(pk, gk, 5.0, mask=mk),
            "accel_2d": float(np.nansum(np.array(acc2) * n) / sum(n)),
        }

    out = {"velocity": {f"pce@{t:.2f}": pv[t] for t in TAUS}, "acceleration": {f"pce@{t:.2f}": pa[t] for t in TAUS}}

    def rmse(p, g):
        ok = np.isfinite(g)
        return float(np.sqrt(np.mean((p[ok] - g[ok]) ** 2)))

    out["mean_baseline"] = {
        "velocity": {f"pce@{t:.2f}": bv[t] for t in TAUS},
        "acceleration": {f"pce@{t:.2f}": ba[t] for t in TAUS},
        "rmse_vel_m_s": rmse(np.broadcast_to(v_mean, vg.shape), vg),
        "rmse_acc_m_s2": rmse(np.broadcast_to(a_mean, ag.shape), ag),
    }
    out["rmse_vel_m_s"], out["rmse_acc_m_s2"] = rmse(vp, vg), rmse(ap, ag)
    out.update(kpm("kp"))
    out["input"] = kpm("ki")
    out["clips"] = len(cat["vp"])
    return out


def evaluate_pva(
    pool, model_path=None, seed: int = 0, repeats: int = 3, device: str = "cpu", progress: bool = True
) -> dict:
    """Metrics over ``pool`` (GroundTruth list) × {static, moving} × ``repeats``; see module doc."""
    import numpy as np

    from ..bench.pva_data import WindowConfig, film_clip
    from ..cues.predict import _load, predict_from_keypoints, resolve_model_path

    path = resolve_model_path(model_path)
    model, extra = _load(path, device)
    # Baseline: predict the training mean everywhere (shows how lenient each PCE threshold is).
    v_mean = model.stats.vel_mean.detach().cpu().double().numpy()
    a_mean = model.stats.acc_mean.detach().cpu().double().numpy()
    vr, ar = extra.get("vel_range"), extra.get("acc_range")
    if vr is None or ar is None:
        raise ValueError(f"{path}: model has no stored PCE reference ranges (extra 'vel_range', 'acc_range')")
    acc_by: dict[str, dict[str, list]] = {}
    jobs = [(g, kind, r) for g in pool for kind in ("static", "moving") for r in range(repeats)]
    from ..core.progress import Progress

    bar = Progress(progress, len(jobs), "eval-pva", unit="sequence")
    for k, (g, kind, r) in enumerate(jobs):
        rng = np.random.default_rng([seed, k])
        w = film_clip(g, rng, WindowConfig(window=g.num_frames, augment=False), kind=kind)
        cues = predict_from_keypoints(
            w["kp_px"],
            w["kp_conf"],
            w["K"],
            g.fps,
            model_path=path,
            device=device,
            source=g.name,
            use_kp_head=True,
            init_joints_cam=w["init_cam"],
            R_w2c=w["R_est"],
            t_w2c=w["t_est"],
        )  # the camera the init carries (issue 27)
        mask = _in_image(w["kp_gt_px"], w["K"]) & (w["kp2d_weight"] > 0)
        d = acc_by.setdefault(kind, {k2: [] for k2 in ("vp", "vg", "ap", "ag", "kp", "ki", "kg", "m")})
        d["vp"].append(cues.vel[1:])
        d["vg"].append(w["vel"][1:])
        d["ap"].append(cues.acc[1:-1])
        d["ag"].append(w["acc"][1:-1])
        d["kp"].append(cues.kp2d)
        d["ki"].append(w["kp_px"])
        d["kg"].append(w["kp_gt_px"])
        d["m"].append(mask)
        bar.advance()
    bar.close()

    def block(parts: list[dict]) -> dict:
        return _block(parts, vr, ar, v_mean, a_mean)

    res = block(list(acc_by.values()))
    res["by_scene"] = {k: block([v]) for k, v in acc_by.items()}
    res["reference_range"] = {"velocity_m_s": list(vr), "acceleration_m_s2": list(ar)}
    res["model"] = str(path)
    res["model_uses_kp_head"] = bool(extra.get("use_kp_head", True))
    res["seed"], res["repeats"] = seed, repeats
    return res


def format_table(res: dict) -> str:
    lines = [
        "PVA-Net on held-out mocap (synthetic cameras + ViTPose-like noise) vs paper (EMDB / RICH)",
        f"{'':<22}{'PCE@0.10':>10}{'PCE@0.05':>10}{'PCE@0.01':>10}",
    ]
    for name in ("velocity", "acceleration"):
        r = res[name]
        lines.append(f"{name + ' (ours)':<22}" + "".join(f"{r[f'pce@{t:.2f}']:>10.1f}" for t in TAUS))
        for k, s in res.get("by_scene", {}).items():
            lines.append(f"{'  ' + k:<22}" + "".join(f"{s[name][f'pce@{t:.2f}']:>10.1f}" for t in TAUS))
        b = res["mean_baseline"][name]
        lines.append(f"{'  mean predictor':<22}" + "".join(f"{b[f'pce@{t:.2f}']:>10.1f}" for t in TAUS))
        lines.append(f"{name + ' (EMDB)':<22}" + "".join(f"{v:>10.1f}" for v in PAPER_EMDB[name]))
        lines.append(f"{name + ' (RICH)':<22}" + "".join(f"{v:>10.1f}" for v in PAPER_RICH[name]))
    mb = res["mean_baseline"]
    lines.append(
        f"per-component RMSE: velocity {res['rmse_vel_m_s']:.3f} m/s (mean predictor {mb['rmse_vel_m_s']:.3f}), "
        f"acceleration {res['rmse_acc_m_s2']:.2f} m/s^2 (mean predictor {mb['rmse_acc_m_s2']:.2f})"
    )
    lines += ["", f"{'':<22}{'PCK@10':>10}{'PCK@5':>10}{'ACCEL':>10}  (px, px/frame^2)"]
    lines.append(
        f"{'input (simulated)':<22}{res['input']['pck@10']:>10.1f}{res['input']['pck@5']:>10.1f}"
        f"{res['input']['accel_2d']:>10.2f}"
    )
    lines.append(f"{'PVA-Net (ours)':<22}{res['pck@10']:>10.1f}{res['pck@5']:>10.1f}{res['accel_2d']:>10.2f}")
    for k, s in res.get("by_scene", {}).items():
        lines.append(
            f"{'  ' + k + ' input':<22}{s['input']['pck@10']:>10.1f}{s['input']['pck@5']:>10.1f}"
            f"{s['input']['accel_2d']:>10.2f}"
        )
        lines.append(f"{'  ' + k + ' PVA-Net':<22}{s['pck@10']:>10.1f}{s['pck@5']:>10.1f}{s['accel_2d']:>10.2f}")
    for ds, P in (("EMDB", PAPER_EMDB), ("RICH", PAPER_RICH)):
        lines.append(f"{'ViTPose-L (' + ds + ')':<22}" + "".join(f"{v:>10.1f}" for v in P["kp_vitpose"]))
        lines.append(f"{'PVA-Net (' + ds + ')':<22}" + "".join(f"{v:>10.1f}" for v in P["kp_pvanet"]))
    return "\n".join(lines)


def _model_recipe(model_path) -> dict:
    """The model's stored training extras (IK settings among them); {} when unreadable here
    (evaluate_pva reports a bad model file itself)."""
    from ..cues.predict import resolve_model_path
    from ..cues.pva.checkpoint import load_checkpoint

    try:
        path = resolve_model_path(model_path)
        extra = load_checkpoint(path).get("extra") or {}
    except Exception:
        return {}
    return {k: extra[k] for k in ("ik_iters", "ik_smooth") if extra.get(k)}


def run(args) -> int:
    import torch

    from ..bench.gt_cache import load_gt_pool
    from ..cues.predict import resolve_model_path
    from ..cues.pva.checkpoint import check_model_file
    from ..io.atomic import check_outputs, save_json
    from .train_pva import retarget_config

    model = resolve_model_path(args.model)
    check_outputs(args, [("--json", args.json)], extra_inputs=[model])  # before any work: never the model file
    check_model_file(model, "--model", need_ranges=True)
    torch.set_num_threads(max(1, args.threads))
    recipe = _model_recipe(args.model)
    pool = load_gt_pool(
        args.mocap,
        args.subsets,
        args.max_clips,
        cache_dir=args.cache_dir,
        cfg=retarget_config(args, recipe),
        progress=not args.quiet,
    )
    if not pool:
        print(f"eval-pva: no clips in {args.subsets} under {args.mocap}", file=sys.stderr)
        return 2
    from ..bench.gt_cache import fit_error_lines

    for line in fit_error_lines(pool, per_clip=True):
        print(line, file=sys.stderr)
    res = evaluate_pva(
        pool, args.model, seed=args.seed, repeats=args.repeats, device=args.device, progress=not args.quiet
    )
    res["subsets"] = list(args.subsets)
    print(format_table(res))
    if args.json:
        save_json(args.json, res)
        print(f"eval-pva: wrote {args.json}")
    return 0
