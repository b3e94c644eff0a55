"""``htd-refine bench``: init vs filters vs HTD-Refine on motion capture with simulated HMR errors.

Test clips (the "dev pool", default ``cmu_131_bvh`` + an even spread of ``bandai_namco_1``)
and a disjoint training pool (default ``bandai_namco_2``, used only to tune the
Savitzky–Golay and One-Euro baselines and the cue noise ranges) are found recursively under
``--mocap`` and retargeted once (cached, :mod:`htd_refine.bench.gt_cache`). Prints tables laid
out like the paper's Tables 1, 2 and 4; see ``docs/benchmark.md``.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from ..core.cue_gates import CUE_GATES, DEFAULT_CUE_GATE

DEFAULT_TEST = "cmu_131_bvh,bandai_namco_1"
DEFAULT_TRAIN = "bandai_namco_2"
#: --quick: small enough for < 10 min on 2 busy CPU cores (see docs/benchmark.md).
QUICK = {"max_clips": 3, "max_frames": 150, "iters": 300, "train_clips": 3}
FULL = {"max_clips": 10, "max_frames": 300, "iters": 1500, "train_clips": 8}


def _csv(s: str) -> list[str]:
    return [x.strip() for x in s.split(",") if x.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mocap", required=True, type=Path, metavar="DIR",
                        help="folder of motion-capture clips (BVH, ASF/AMC, DeepMimic, ASE), searched recursively")
    parser.add_argument(
        "--scenes", default="static,moving", help="camera kinds: static (RICH-like), moving (EMDB-like)"
    )
    parser.add_argument(
        "--camera-regime",
        default=None,
        metavar="LIST",
        help="camera regimes as users film (issue 27) instead of --scenes: 'all' or a comma list of "
        "tripod, handheld_gentle, handheld_strong, walking, pan, orbit (orbit is held out of "
        "PVA-Net's training)",
    )
    parser.add_argument(
        "--camera-source",
        default="roots,exact,slam",
        help="camera each init carries (comma list, default all): roots = recovered from the init's world "
        "and in-camera roots (as GVHMR users do), exact = the true camera with its shake, slam = the "
        "true camera with slow drift and a layout scale error x0.7-1.3",
    )
    parser.add_argument("--init", default="tram,gvhmr,human3r", help="simulated initializations: tram, gvhmr, human3r")
    parser.add_argument(
        "--methods",
        default=None,
        help="comma list of init, traj_filter, savgol, one_euro, htd_refine, htd_wo_vel, htd_wo_acc, "
        "htd_wo_vel_acc, htd_wo_postproc, htd_wo_scale (diagnostic), or 'all' (default: all but the "
        "diagnostic; with --quick: no ablations)",
    )
    parser.add_argument("--ablations", action="store_true", help="add the Table 4 ablations (also with --quick)")
    parser.add_argument(
        "--ablation-inits",
        default="tram",
        help="inits the ablations run for ('all' for every init; default tram, as Table 4)",
    )
    parser.add_argument(
        "--ablation-scenes",
        default="all",
        help="scenes the ablations run for ('all' or e.g. 'moving', as Table 4 on EMDB)",
    )
    parser.add_argument(
        "--max-clips",
        type=int,
        default=None,
        help=f"test clips in all, spread over the test subsets (default {FULL['max_clips']}, "
        f"quick {QUICK['max_clips']})",
    )
    parser.add_argument(
        "--train-clips",
        type=int,
        default=None,
        help=f"training clips per training subset (default {FULL['train_clips']}, quick {QUICK['train_clips']})",
    )
    parser.add_argument(
        "--max-frames",
        type=int,
        default=None,
        help=f"crop clips to their central N frames at 30 fps (default {FULL['max_frames']}, "
        f"quick {QUICK['max_frames']})",
    )
    parser.add_argument(
        "--test-subsets", default=DEFAULT_TEST, help="top-level folders of --mocap holding the test clips"
    )
    parser.add_argument("--train-subsets", default=DEFAULT_TRAIN, help="top-level folders holding the training clips")
    _add_run_arguments(parser)
    _add_output_arguments(parser)


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Seed, iterations, solver, cues and the other knobs of a run (after the data options)."""
    parser.add_argument("--seed", type=int, default=0, help="root seed of every random draw")
    parser.add_argument(
        "--iters",
        type=int,
        default=None,
        help=f"optimizer iterations (default {FULL['iters']} as the paper, quick {QUICK['iters']})",
    )
    parser.add_argument(
        "--solver",
        choices=("adam", "lm"),
        default="lm",
        help="solver of the HTD-Refine rows: lm (converged Gauss-Newton/LM, default, as refine) or adam "
        "(the paper's 1,500-step schedule; see docs/optimizer.md)",
    )
    parser.add_argument(
        "--cues",
        choices=("sim", "pva"),
        default="sim",
        help="sim: simulated PVA-like cues; pva: PVA-Net on the simulated 2D keypoints (--pva-model)",
    )
    parser.add_argument(
        "--pva-model",
        default=None,
        metavar="PATH",
        help="PVA-Net checkpoint for --cues pva (default: the shipped model)",
    )
    parser.add_argument(
        "--cue-gate",
        choices=CUE_GATES,
        default=DEFAULT_CUE_GATE,
        help="gates on the PVA-Net cues for --cues pva, as refine --cue-gate (default calibrated)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="small preset: 3 test clips of <= 150 frames, 300 iterations, all inits, both scenes, no ablations",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="processes over (clip, scene, init) tasks (one torch thread each)"
    )


def _add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """Outputs (JSON, Markdown, plots), progress and the stress options (after the run options)."""
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write results + _meta as JSON")
    parser.add_argument("--markdown", type=Path, default=None, metavar="OUT", help="write the tables as Markdown")
    parser.add_argument(
        "--plots",
        type=Path,
        default=None,
        metavar="DIR",
        help="write speed/acceleration plots (GT, init, refined) of the first clips here",
    )
    parser.add_argument("--plot-clips", type=int, default=2, help="how many test clips get plots (default 2)")
    parser.add_argument(
        "--filter-params",
        type=Path,
        default=None,
        metavar="JSON",
        help="reuse the tuned filter parameters of a previous --json output instead of tuning again",
    )
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        metavar="DIR",
        help="ground-truth cache root (default $HTD_REFINE_CACHE or ~/.cache/htd-refine)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--offsets",
        default=None,
        metavar="LO,HI",
        help="stress: move each init by a camera-space offset of LO-HI m (random direction) away from "
        "its keypoints, e.g. 0.3,1.5 (htd_refine.bench.stress)",
    )
    parser.add_argument(
        "--slam-scales",
        default=None,
        metavar="LO,HI",
        help="stress: SLAM layout scale drawn log-uniformly from LO-HI (default U(0.7,1.3)), e.g. 0.5,2",
    )


def _range(value, flag: str):
    """``LO,HI`` → (lo, hi) floats, or None."""
    from ..core.errors import InputError

    if value is None:
        return None
    try:
        lo, hi = (float(x) for x in value.split(","))
    except ValueError:
        raise InputError(f"{flag} must be LO,HI (two numbers), got {value!r}") from None
    if not (0 <= lo <= hi):
        raise InputError(f"{flag} must satisfy 0 <= LO <= HI, got {value!r}")
    return (lo, hi)


def _spread(pools: list[list], n: int) -> list:
    """Round-robin over subsets so that n clips mix every subset."""
    out, k = [], 0
    while len(out) < n and any(k < len(p) for p in pools):
        for p in pools:
            if k < len(p) and len(out) < n:
                out.append(p[k])
        k += 1
    return out


def dev_pools(mocap, max_clips: int, train_clips: int, max_frames: int, fps: float = 30.0):
    """The dev benchmark pool as benchmark scripts use it: (test GTs, train GTs), default subsets, cropped
    to ``max_frames`` (:func:`htd_refine.bench.runner.prepare_clips`); ``mocap`` None = ``<data>/mocap``."""
    import argparse
    from pathlib import Path

    from ..bench.runner import prepare_clips
    from ..data import data_dir

    ns = argparse.Namespace(
        mocap=Path(mocap) if mocap else data_dir() / "mocap",
        test_subsets=DEFAULT_TEST,
        train_subsets=DEFAULT_TRAIN,
        cache=None,
        no_progress=True,
    )
    test, train = load_pools(ns, max_clips, train_clips, int(fps))
    return prepare_clips(test, max_frames, int(fps)), prepare_clips(train, max_frames, int(fps))


def load_pools(args, max_clips: int, train_clips: int, min_frames: int):
    """(test GTs, train GTs) from ``args.mocap``; InputError for a bad folder or subset."""
    from ..bench.gt_cache import load_gt_pool
    from ..core.errors import InputError

    root = args.mocap
    if not root.is_dir():
        raise InputError(f"{root}: --mocap folder does not exist")
    test_subsets, train_subsets = _csv(args.test_subsets), _csv(args.train_subsets)
    overlap = set(test_subsets) & set(train_subsets)
    if overlap:
        raise InputError(
            f"--test-subsets and --train-subsets share {sorted(overlap)}: filters must be tuned on other clips"
        )
    progress = not args.no_progress
    try:
        per = -(-max_clips // max(len(test_subsets), 1))
        pools = []
        for s in test_subsets:
            gts = [
                g
                for g in load_gt_pool(root, [s], max_clips=per, cache_dir=args.cache, progress=progress)
                if g.num_frames >= min_frames
            ]
            pools.append(gts)
        test = _spread(pools, max_clips)
        train = (
            [
                g
                for g in load_gt_pool(
                    root, train_subsets, max_clips=train_clips, cache_dir=args.cache, progress=progress
                )
                if g.num_frames >= min_frames
            ]
            if train_subsets
            else []
        )
    except FileNotFoundError as e:
        raise InputError(str(e)) from None
    return test, train


def _bench_config(args):
    """The :class:`BenchConfig` of the command line, and (max clips, training clips, max frames, iterations)."""
    from ..bench.runner import ABLATION_METHODS, ALL_METHODS, BASE_METHODS, BenchConfig
    from ..core.errors import InputError

    preset = QUICK if args.quick else FULL
    max_clips = args.max_clips or preset["max_clips"]
    train_clips = args.train_clips or preset["train_clips"]
    max_frames = args.max_frames or preset["max_frames"]
    iters = preset["iters"] if args.iters is None else args.iters
    if args.methods is None or args.methods == "all":
        methods = list(ALL_METHODS) if (args.methods == "all" or not args.quick) else list(BASE_METHODS)
    else:
        methods = _csv(args.methods)
    if args.ablations:
        methods += [m for m in ABLATION_METHODS if m not in methods]
    abl_inits = None if args.ablation_inits == "all" else _csv(args.ablation_inits)
    fparams = None
    if args.filter_params is not None:
        try:
            fparams = json.loads(args.filter_params.read_text())["_meta"]["filter_params"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise InputError(
                f"{args.filter_params}: no usable '_meta.filter_params' ({e.__class__.__name__}: {e})"
            ) from None
    scenes = _csv(args.scenes)
    if getattr(args, "camera_regime", None):
        from ..bench.scenes import CAMERA_REGIMES

        scenes = list(CAMERA_REGIMES) if args.camera_regime == "all" else _csv(args.camera_regime)
    cfg = BenchConfig(
        scenes=scenes,
        camera_sources=_csv(args.camera_source),
        inits=_csv(args.init),
        methods=methods,
        ablation_inits=abl_inits,
        ablation_scenes=None if args.ablation_scenes == "all" else _csv(args.ablation_scenes),
        seed=args.seed,
        iters=iters,
        solver=args.solver,
        max_frames=max_frames,
        cues=args.cues,
        pva_model=args.pva_model,
        cue_gate=args.cue_gate,
        workers=max(1, args.workers),
        plots_dir=str(args.plots) if args.plots else None,
        plot_clips=args.plot_clips,
        filter_params=fparams,
        progress=not args.no_progress,
        offset_m=_range(args.offsets, "--offsets"),
        slam_scales=_range(args.slam_scales, "--slam-scales"),
    )
    try:
        cfg.validate()
    except ValueError as e:
        raise InputError(f"bench: {e}") from None
    return cfg, (max_clips, train_clips, max_frames, iters)


def _report(args, res: dict, cfg, test, t0: float, t_data: float) -> None:
    """Print the tables and the worst case per clip; write --markdown and --json."""
    from ..bench.runner import INITS
    from ..bench.tables import paper_tables
    from ..io.atomic import save_json, save_text

    res["_meta"]["wall_time_s_with_data"] = time.perf_counter() - t0
    text = paper_tables(res, markdown=False, inits=[i for i in INITS if i in cfg.inits])
    print(text)
    from ..bench.worst import summary, worst_case_text

    for meth in ("htd_refine", "htd_wo_guard"):  # per clip, not pooled (issue 25)
        if meth in cfg.methods:
            print("\n" + worst_case_text(res, meth))
            res["_meta"].setdefault("worst_case", {})[meth] = summary(res, meth)
    m = res["_meta"]
    print(
        f"\n{len(test)} clips ({sum(c['frames'] for c in m['clips'])} frames), seed {cfg.seed}, "
        f"wall time {m['wall_time_s_with_data']:.0f} s (data {t_data:.0f} s, "
        f"filter tuning {m['timings_s']['filter_tuning_s']:.0f} s)"
    )
    if args.markdown:
        worst = "".join(
            f"\n\n#### Worst case per clip ({m} / init)\n\n" + worst_case_text(res, m, markdown=True)
            for m in ("htd_refine", "htd_wo_guard")
            if m in cfg.methods
        )
        save_text(
            args.markdown, paper_tables(res, markdown=True, inits=[i for i in INITS if i in cfg.inits]) + worst + "\n"
        )
    if args.json:
        save_json(args.json, res)
        print(f"wrote {args.json}", file=sys.stderr)


def run(args) -> int:
    from ..bench.runner import run_benchmark
    from ..core.errors import InputError

    cfg, (max_clips, train_clips, max_frames, iters) = _bench_config(args)
    t0 = time.perf_counter()
    test, train = load_pools(args, max_clips, train_clips, cfg.min_frames)
    if not test:
        raise InputError(f"{args.mocap}: no test clips found in subsets {args.test_subsets}")
    t_data = time.perf_counter() - t0
    for pool, what in ((test, "test"), (train, "train")):
        for g in pool:
            print(
                f"bench: {what} clip {g.name} ({getattr(g, 'subset', '')}, {g.skeleton}): {g.num_frames} frames, "
                f"retarget fit error {g.fit_error_mm_mean:.1f} mm mean, {g.fit_error_mm_max:.0f} mm max",
                file=sys.stderr,
            )
    print(
        f"bench: {len(test)} test clips, {len(train)} training clips, scenes {cfg.scenes}, camera sources "
        f"{list(cfg.camera_sources)}, inits {cfg.inits}, solver {cfg.solver}, "
        f"{iters} iterations, clips cropped to <= {max_frames} frames",
        file=sys.stderr,
    )
    command = (
        "htd-refine bench " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if len(sys.argv) > 1 and sys.argv[1] == "bench"
        else None
    )
    try:
        res = run_benchmark(test, train, cfg, extra_meta={"command": command, "data_s": t_data})
    except ValueError as e:
        raise InputError(f"bench: {e}") from None
    _report(args, res, cfg, test, t0, t_data)
    return 0
