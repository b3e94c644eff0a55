"""Issue 27: the paper's ablation (keypoints only / w/o vel / w/o acc / full) with PVA-Net's *own* cues,
per camera regime, for TRAM-, GVHMR- and Human3R-like inits, several seeds and one or more models.

    PYTHONPATH=src python benchmarks/pva_camera_regimes.py --mocap ../shared/data/mocap \
        --models shipped runs/i27/pva_cam.pt --seeds 0 1 [--regimes all] [--json OUT.json] [--markdown OUT.md]

Test clips: ``cmu_131_bvh`` (the one mocap folder no PVA-Net saw), cropped to ``--max-frames``; camera
source ``exact`` (the optimiser refines with the camera that filmed the clip, hand shake included, as
``refine`` with a given camera does); LM solver, the ``bench --quick`` iteration count. Every method of a
(clip, regime, init) uses the same PVA-Net cues (``bench --cues pva``).

Checks printed per model (seed mean; "seed noise" of a cell = the largest |seed a − seed b| of the rows
compared, so a difference counts only beyond it):

* full ≤ keypoints only on MPJAE and on FS in every (init, regime) cell;
* GVHMR-like: full MPJAE ≥ 20 % below the init's in every regime, FS ≤ the init's or ≤ 1.1 × the truth's;
* the held-out regime (``orbit``) within 10 % of the trained regimes' mean MPJAE (full, per init).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

METHODS = ("init", "htd_wo_vel_acc", "htd_wo_vel", "htd_wo_acc", "htd_refine")
TITLES = {
    "init": "init",
    "htd_wo_vel_acc": "kp only",
    "htd_wo_vel": "w/o vel",
    "htd_wo_acc": "w/o acc",
    "htd_refine": "full",
}
INIT_TITLES = {"tram": "TRAM-like", "gvhmr": "GVHMR-like", "human3r": "Human3R-like"}
#: model flags -> predict_cues(gate=...): #gate the default "camera", #gate0 it without its tolerance, #gate1 round
#: 2's "full-share", #gateadapt round 3's opt-in "adaptive", #gatecont round 4's "continuous", #gateall "all",
#: #gatecons round 5's "consistent" (the default)
GATE_FLAGS = {"gate": "camera", "gate0": "camera", "gate1": "full-share", "gateadapt": "adaptive",
              "gatecont": "continuous", "gateall": "all", "gatecons": "consistent"}


def run_one(
    test, model: str, seed: int, regimes, inits, iters: int, max_frames: int, source: str, methods=METHODS
) -> dict:
    """One seed of one model; ``MODEL#noconf`` = that model with its vel_conf / acc_conf dropped (all ones),
    ``MODEL#<flag>`` of :data:`GATE_FLAGS` = with that ``predict_cues(gate=...)`` (htd_refine.cues.gate)."""
    import htd_refine.bench.task as task
    from htd_refine.bench.runner import BenchConfig, run_benchmark
    from htd_refine.cues.predict import predict_cues

    model, _, flag = model.partition("#")
    if flag == "noconf":
        task.load_pva_predictor = lambda: (
            lambda seq, path, **kw: predict_cues(seq, path, **kw).replace(vel_conf=None, acc_conf=None)
        )
    elif flag in GATE_FLAGS:  # the cue gates of htd_refine.cues.gate
        how = GATE_FLAGS[flag]
        if flag == "gate0":  # round 3's carried-share gate without its tolerance (measured on the way)
            import htd_refine.cues.gate as gate_module

            gate_module.TOLERATED_MS = 0.0
        task.load_pva_predictor = lambda: (
            lambda seq, path, **kw: predict_cues(seq, path, **{**kw, "gate": how})
        )
    elif flag:
        raise SystemExit(f"unknown model flag #{flag} (known: #noconf, #{', #'.join(GATE_FLAGS)})")
    else:
        task.load_pva_predictor = lambda: predict_cues

    cfg = BenchConfig(
        scenes=tuple(regimes),
        camera_sources=(source,),
        inits=tuple(inits),
        methods=list(methods),
        ablation_inits=None,
        ablation_scenes=None,
        seed=seed,
        iters=iters,
        solver="lm",
        max_frames=max_frames,
        cues="pva",
        pva_model=None if model == "shipped" else model,
        cue_gate="off",  # a plain model: its own cue weights; the #gate flags set theirs
        workers=1,
        progress=False,
    )
    return run_benchmark(test, [], cfg)


def test_pool(args) -> list:
    """The test clips of ``args`` (``--subsets``, ``--max-clips``, ``--cached-only``, ``--min-frames``, ``--clips``),
    uncropped."""
    from htd_refine.bench.gt_cache import load_gt_pool

    keep = (lambda g: True) if not getattr(args, "clips", None) else (lambda g: g.name in args.clips)
    if not args.cached_only:
        return [g for g in load_gt_pool(args.mocap, args.subsets, args.max_clips, progress=False) if keep(g)]
    pool = [g for g in load_gt_pool(args.mocap, args.subsets, None, progress=False, cached_only=True)
            if g.num_frames >= args.min_frames and keep(g)]
    if len(pool) > args.max_clips:  # spread evenly over the sorted list, as load_gt_pool's max_clips
        pool = [pool[int(i)] for i in np.linspace(0, len(pool) - 1, args.max_clips).round()]
    return pool


def crop_clip(gt, max_frames: int, where: str):
    """``max_frames`` frames of a clip: the central ones (the benchmark's own crop), the first or the last."""
    from dataclasses import replace

    from htd_refine.bench.runner import crop_gt

    T = gt.num_frames
    if where == "center" or T <= max_frames:
        return crop_gt(gt, max_frames)
    s = 0 if where == "head" else T - max_frames
    keys = ("global_orient", "body_pose", "transl", "joints", "coco17", "feet")
    out = replace(gt, name=f"{gt.name}[{s}:{s + max_frames}]",
                  **{k: np.asarray(getattr(gt, k))[s : s + max_frames] for k in keys})
    if hasattr(gt, "subset"):
        out.subset = gt.subset
    return out


def cell(res: dict, init: str, regime: str, source: str, method: str, metric: str) -> float:
    try:
        v = res[init][f"{regime}/{source}"][method][metric]
        return float("nan") if v is None else float(v)
    except KeyError:
        return float("nan")


def gt_fs(res: dict) -> float:
    g = res.get("_meta", {}).get("gt_feet") or {}
    v = g.get("fs")
    return float("nan") if v is None else float(v)


def summarize(runs: list[dict], regimes, inits, source: str, held_out, methods=METHODS) -> tuple[list[str], dict]:
    """Markdown lines and the check results for the runs (seeds) of one model."""
    METHODS = tuple(methods)  # noqa: N806 (the columns shown)
    lines = [
        "| init | regime | " + " | ".join(f"{TITLES[m]} MPJAE / FS" for m in METHODS) + " |",
        "|---|---|" + "---|" * len(METHODS),
    ]
    checks = {"full_vs_kp": [], "gvhmr_mpjae": [], "gvhmr_fs": [], "held_out": []}
    fs_truth = float(np.nanmean([gt_fs(r) for r in runs]))
    for init in inits:
        for regime in regimes:
            vals = {
                m: {k: np.array([cell(r, init, regime, source, m, k) for r in runs]) for k in ("mpjae", "fs")}
                for m in METHODS
            }
            row = [INIT_TITLES.get(init, init), regime + (" (held out)" if regime in held_out else "")]
            for m in METHODS:
                row.append(f"{np.nanmean(vals[m]['mpjae']):.2f} / {np.nanmean(vals[m]['fs']):.1f}")
            lines.append("| " + " | ".join(row) + " |")
            for k in ("mpjae", "fs"):
                full, kp = vals["htd_refine"][k], vals["htd_wo_vel_acc"][k]
                # a run pooled by --combine may lack this init (NaN): the spread of the runs that have it
                spread = [float(np.nanmax(x) - np.nanmin(x)) for x in (full, kp) if np.isfinite(x).sum() > 1]
                noise = max(spread, default=0.0)
                ok = bool(np.nanmean(full) <= np.nanmean(kp) + noise)
                checks["full_vs_kp"].append(
                    {
                        "init": init,
                        "regime": regime,
                        "metric": k,
                        "full": float(np.nanmean(full)),
                        "kp_only": float(np.nanmean(kp)),
                        "noise": noise,
                        "ok": ok,
                    }
                )
            if init == "gvhmr":
                f, i0 = np.nanmean(vals["htd_refine"]["mpjae"]), np.nanmean(vals["init"]["mpjae"])
                checks["gvhmr_mpjae"].append(
                    {
                        "regime": regime,
                        "full": float(f),
                        "init": float(i0),
                        "reduction": float(1 - f / i0),
                        "ok": bool(f <= 0.8 * i0),
                    }
                )
                ff, fi = np.nanmean(vals["htd_refine"]["fs"]), np.nanmean(vals["init"]["fs"])
                checks["gvhmr_fs"].append(
                    {
                        "regime": regime,
                        "full": float(ff),
                        "init": float(fi),
                        "truth": fs_truth,
                        "ok": bool(ff <= fi or ff <= 1.1 * fs_truth),
                    }
                )
        trained = [
            np.nanmean([cell(r, init, g, source, "htd_refine", "mpjae") for r in runs])
            for g in regimes
            if g not in held_out
        ]
        for g in held_out:
            if g in regimes and trained:
                h = float(np.nanmean([cell(r, init, g, source, "htd_refine", "mpjae") for r in runs]))
                ref = float(np.mean(trained))
                checks["held_out"].append(
                    {
                        "init": init,
                        "regime": g,
                        "mpjae": h,
                        "trained_mean": ref,
                        "ratio": h / ref,
                        "ok": bool(h <= 1.1 * ref),
                    }
                )
    lines.append(f"\nFS of the truth: {fs_truth:.1f} mm")
    return lines, checks


def check_lines(checks: dict) -> list[str]:
    out = []
    bad = [c for c in checks["full_vs_kp"] if not c["ok"]]
    out.append(
        f"full <= keypoints only (beyond seed noise): "
        f"{len(checks['full_vs_kp']) - len(bad)}/{len(checks['full_vs_kp'])} cells"
        + (
            ""
            if not bad
            else "; fails: "
            + ", ".join(
                f"{c['init']}/{c['regime']} {c['metric']} {c['full']:.2f} vs "
                f"{c['kp_only']:.2f} (noise {c['noise']:.2f})"
                for c in bad
            )
        )
    )
    for c in checks["gvhmr_mpjae"]:
        out.append(
            f"GVHMR-like {c['regime']}: MPJAE {c['init']:.2f} -> {c['full']:.2f} ({100 * c['reduction']:.0f} % below; "
            f"needs >= 20 %) {'ok' if c['ok'] else 'FAIL'}"
        )
    for c in checks["gvhmr_fs"]:
        out.append(
            f"GVHMR-like {c['regime']}: FS {c['init']:.1f} -> {c['full']:.1f} mm (truth {c['truth']:.1f}) "
            f"{'ok' if c['ok'] else 'FAIL'}"
        )
    for c in checks["held_out"]:
        out.append(
            f"held out {c['regime']} ({c['init']}): MPJAE {c['mpjae']:.2f} vs trained regimes {c['trained_mean']:.2f} "
            f"(x{c['ratio']:.2f}; needs <= 1.10) {'ok' if c['ok'] else 'FAIL'}"
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--models", nargs="+", default=["shipped"], help="'shipped' or model files")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--regimes", default="all", help="'all' or a comma list of htd_refine.bench.scenes.CAMERA_REGIMES")
    ap.add_argument("--inits", default="tram,gvhmr,human3r",
                    help="presets, or 'PRESET*k': its per-frame noise times k (htd_refine.bench.init_variants)")
    ap.add_argument("--camera-source", default="exact")
    ap.add_argument("--max-clips", type=int, default=3)
    ap.add_argument("--subsets", nargs="+", default=["cmu_131_bvh"],
                    help="mocap folders of the test clips (cmu_131_bvh: the one no PVA-Net trained on; any other is "
                    "PVA-Net training data, i.e. clips a gate's constants were not read off, with optimistic cues)")
    ap.add_argument("--cached-only", action="store_true",
                    help="only clips whose retargeted ground truth is cached (no retargeting), at least --min-frames "
                    "long, at most --max-clips of them in all")
    ap.add_argument("--min-frames", type=int, default=150, help="with --cached-only: the shortest clip taken")
    ap.add_argument("--clips", nargs="+", default=None, metavar="NAME",
                    help="only these clips (names as printed, without the crop), e.g. to pin a --cached-only pool")
    ap.add_argument("--crop", choices=("center", "head", "tail"), default="center",
                    help="which --max-frames frames of a longer clip (center: the regime table's)")
    ap.add_argument("--max-frames", type=int, default=150)
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument(
        "--methods",
        default=",".join(METHODS),
        help="columns (init and htd_wo_vel_acc, htd_refine are needed for the checks); "
        "default: init, keypoints only, w/o vel, w/o acc, full",
    )
    ap.add_argument("--json", default=None)
    ap.add_argument("--markdown", default=None)
    ap.add_argument(
        "--combine",
        nargs="+",
        default=None,
        metavar="JSON",
        help="no runs: pool the --json outputs of earlier runs (e.g. one seed per process) per model and print",
    )
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.scenes import CAMERA_REGIMES, HELD_OUT_REGIMES

    if not os.path.isdir(args.mocap):
        print(f"{args.mocap}: no mocap folder (needs ../shared/data/mocap/cmu_131_bvh)", file=sys.stderr)
        return 2
    regimes = list(CAMERA_REGIMES) if args.regimes == "all" else [r for r in args.regimes.split(",") if r]
    if args.combine:
        pooled: dict = {}
        for path in args.combine:
            with open(path) as f:
                d = json.load(f)
            for model, v in d["models"].items():
                pooled.setdefault(model, []).extend(v["runs"])
            print(f"{path}: `{d['command']}` ({d['machine']})")
        methods = [m for m in args.methods.split(",") if m]
        for model, runs in pooled.items():
            lines, checks = summarize(
                runs, regimes, [i for i in args.inits.split(",") if i], args.camera_source, HELD_OUT_REGIMES, methods
            )
            print(
                "\n".join(
                    [f"\n### model: {model} ({len(runs)} runs pooled; MPJAE m/s², FS mm, mean)", ""]
                    + lines
                    + [""]
                    + [f"- {c}" for c in check_lines(checks)]
                )
            )
        return 0
    from htd_refine.bench.init_variants import register_init_variants

    inits = register_init_variants([i for i in args.inits.split(",") if i])
    methods = [m for m in args.methods.split(",") if m]
    missing = [m for m in ("init", "htd_wo_vel_acc", "htd_refine") if m not in methods]
    if missing:
        print(f"--methods must include {missing} (the checks compare them)", file=sys.stderr)
        return 2
    test = [crop_clip(g, args.max_frames, args.crop) for g in test_pool(args)]
    command = "python benchmarks/pva_camera_regimes.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    machine = (f"{platform.machine()} {os.cpu_count()} CPU cores, torch {torch.__version__}, 1 thread, "
               f"load {os.getloadavg()[0]:.1f}")
    out = {"command": command, "machine": machine, "models": {}}
    md = [f"`{command}`", "", f"Machine: {machine}", ""]
    for model in args.models:
        runs = []
        for seed in args.seeds:
            t0 = time.perf_counter()
            runs.append(
                run_one(test, model, seed, regimes, inits, args.iters, args.max_frames, args.camera_source, methods)
            )
            print(f"{model} seed {seed}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        lines, checks = summarize(runs, regimes, inits, args.camera_source, HELD_OUT_REGIMES, methods)
        md += (
            [f"### model: {model} (seeds {args.seeds}; MPJAE m/s², FS mm, seed mean)", ""]
            + lines
            + [""]
            + [f"- {c}" for c in check_lines(checks)]
            + [""]
        )
        out["models"][model] = {
            "runs": [
                {k: v for k, v in r.items() if k != "_meta"}
                | {"_meta": {k: r["_meta"].get(k) for k in ("gt_feet", "wall_time_s", "per_clip")}}
                for r in runs
            ],
            "checks": checks,
        }
    text = "\n".join(md)
    print(text)
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, out)
    if args.markdown:
        from htd_refine.io.atomic import save_text

        save_text(args.markdown, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
