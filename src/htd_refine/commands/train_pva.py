"""``htd-refine train-pva --mocap DIR``: train PVA-Net (keypoint encoder) on motion capture.

The defaults are the recipe of the shipped model (its card gives the exact command).

Ground truth is retargeted once and cached (:mod:`htd_refine.bench.gt_cache`); every clip is
then filmed ``--films`` times by virtual cameras with detector-like noise and a simulated HMR
initialization (:class:`htd_refine.bench.pva_data.FilmBank`), and windows are cut from those
films for every step (:mod:`htd_refine.cues.train`). The film bank's cost is printed apart
from the network's.
"""
from __future__ import annotations

import shlex
import sys


def _add_file_arguments(p) -> None:
    """The mocap root, the model file and the training checkpoints."""
    p.add_argument(
        "--mocap", required=True, metavar="DIR", help="mocap root (folders bandai_namco_1, ..., cmu_131_bvh)"
    )
    p.add_argument("--out", default="pva_keypoint.pt", metavar="MODEL.pt", help="model file to write")
    p.add_argument("--ckpt", default=None, metavar="CKPT", help="training checkpoint (default: <out stem>.ckpt.pt)")
    p.add_argument("--resume", default=None, metavar="CKPT", help="continue a run from its training checkpoint")
    p.add_argument("--ckpt-every", type=int, default=200, metavar="K", help="checkpoint + validate every K steps")


def _add_network_arguments(p) -> None:
    """Steps, LR schedule, batch and window, and the transformer's size."""
    p.add_argument("--steps", type=int, default=4500, help="optimizer steps (the LR schedule ends at the last one)")
    p.add_argument(
        "--schedule",
        choices=("cosine", "step"),
        default="cosine",
        help="cosine: 3 %% warm-up then cosine to 2 %% of --lr; step: halve at 40/60/80 %%",
    )
    p.add_argument("--batch", type=int, default=16, help="windows per step")
    p.add_argument("--window", type=int, default=64, help="frames per window (paper: 120)")
    p.add_argument("--width", type=int, default=64, help="transformer width C")
    p.add_argument("--blocks", type=int, default=6, help="temporal transformer blocks (paper: 8)")
    p.add_argument("--heads", type=int, default=4, help="attention heads (width/heads should be a multiple of 16)")


def _add_stream_arguments(p) -> None:
    """The network's inputs and heads beyond the paper's (init and camera streams, uncertainty, fine-tuning)."""
    p.add_argument(
        "--stream",
        choices=("init", "keypoints"),
        default="init",
        help="init: the HMR initialization's camera-space joints are a second input (beyond the paper); "
        "keypoints: 2D detections only (the paper's input)",
    )
    p.add_argument(
        "--dyn-base",
        choices=("init", "none"),
        default="init",
        help="with --stream init: the velocity/acceleration heads predict a correction of the init's "
        "smoothed dynamics (init) or the dynamics alone (none)",
    )
    p.add_argument(
        "--camera-regimes",
        default=None,
        metavar="LIST",
        help="camera regimes to film with (htd_refine.bench.scenes.TRAIN_REGIMES, comma-separated, or 'train' "
        "for all of them; default: the historic static/moving draw)",
    )
    p.add_argument(
        "--camera-stream",
        action="store_true",
        help="the camera's per-frame motion is an input (beyond the paper; needs --stream init)",
    )
    p.add_argument(
        "--dyn-frame",
        choices=("camera", "stabilised"),
        default="camera",
        help="targets in each frame's camera (the paper's) or stabilised (camera motion removed; "
        "needs --camera-stream)",
    )
    p.add_argument("--uncertainty", action="store_true", help="per joint-frame uncertainty heads (vel_conf / acc_conf)")
    p.add_argument(
        "--init-from",
        default=None,
        metavar="MODEL.pt",
        help="start from this model's weights (fine-tune; e.g. the shipped model); new inputs/heads start neutral",
    )


def _add_data_arguments(p) -> None:
    """Which mocap clips train and validate, the ground-truth cache and its retargeting IK settings."""
    p.add_argument(
        "--max-clips", type=int, default=None, metavar="N", help="at most N files per subset (spread evenly)"
    )
    p.add_argument(
        "--train-subsets",
        nargs="+",
        default=None,
        metavar="NAME",
        help="top-level mocap folders to train on (default: every folder present except the validation ones)",
    )
    p.add_argument(
        "--val-subsets",
        nargs="+",
        default=None,
        metavar="NAME",
        help="folders to validate on (default: cmu_131_bvh; 'none' for no validation)",
    )
    p.add_argument(
        "--cache-dir", default=None, help="ground-truth cache root (default $HTD_REFINE_CACHE or ~/.cache/htd-refine)"
    )
    p.add_argument(
        "--ik-iters",
        type=int,
        default=None,
        metavar="N",
        help="retargeting IK iterations (default 400; the shipped model: 200)",
    )
    p.add_argument(
        "--ik-smooth",
        type=float,
        default=None,
        metavar="W",
        help="retargeting IK temporal weight on rotations (default 1e-3; the shipped model: 1e-2, "
        "which removes the IK's own frame-to-frame jitter from the acceleration targets)",
    )


def add_arguments(p) -> None:
    _add_file_arguments(p)
    _add_network_arguments(p)
    _add_stream_arguments(p)
    p.add_argument("--films", type=int, default=8, metavar="N", help="times every clip is filmed for the film bank")
    p.add_argument(
        "--grow",
        action="store_true",
        help="start from the training clips already in the ground-truth cache and add the others at "
        "each checkpoint as a separate cache job retargets them (exact --resume needs a full cache)",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=1e-3,
        help="AdamW peak learning rate (paper: 2e-4 for 100 epochs; higher suits a few thousand steps)",
    )
    p.add_argument(
        "--alpha-kp",
        type=float,
        default=300.0,
        help="weight of the keypoint and temporal-gradient losses (box-normalized units)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    _add_data_arguments(p)
    p.add_argument("--stats-windows", type=int, default=256, help="windows to fit target statistics and PCE ranges on")
    p.add_argument(
        "--stop-after",
        type=int,
        default=None,
        metavar="N",
        help="stop this session after N steps with a checkpoint (continue with --resume)",
    )
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda, ...)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def retarget_config(args, recipe: dict | None = None):
    """The ground truth's IK settings: ``--ik-iters`` / ``--ik-smooth``, else ``recipe`` (a model's
    ``extra``, so that ``eval-pva`` scores a model on the ground truth it was trained on), else
    :class:`RetargetConfig`'s defaults."""
    from ..bench.retarget import RetargetConfig

    recipe = recipe or {}
    iters = getattr(args, "ik_iters", None) or recipe.get("ik_iters")
    smooth = getattr(args, "ik_smooth", None) or recipe.get("ik_smooth")
    kw: dict = {}
    if iters:
        kw.update(iters=int(iters), root_iters=max(1, int(iters) // 6))
    if smooth:
        kw["w_smooth"] = float(smooth)
    return RetargetConfig(**kw)


def resolve_subsets(root, requested, default, exclude=()) -> list[str]:
    """Requested subsets, or the defaults present under ``root``, or (if none) every other subset."""
    from ..bench.gt_cache import list_sources

    present = sorted({s for s, _ in list_sources(root)})
    if requested is not None:
        return [s for s in requested if s.lower() != "none"]
    chosen = [s for s in default if s in present]
    return chosen or [s for s in present if s not in exclude]


def _check_paths(args) -> None:
    """Before any work: the model and checkpoint paths are writable and never the --resume file's model."""
    from ..io.atomic import check_output_path, check_outputs

    out = check_outputs(args, [("--out", args.out)])[0]
    check_output_path(args.ckpt or out.with_name(out.stem + ".ckpt.pt"), flag="--ckpt", outputs=[("--out", out)])
    if args.resume:
        from ..cues.train import check_training_checkpoint

        check_training_checkpoint(args.resume, "--resume")


def _subsets(root, args):
    """The validation and training mocap subsets under ``root`` (``--val-subsets`` / ``--train-subsets``)."""
    from ..cues.train import DEFAULT_TRAIN_SUBSETS, DEFAULT_VAL_SUBSETS

    val_sub = resolve_subsets(root, args.val_subsets, DEFAULT_VAL_SUBSETS)
    if args.val_subsets is None and not any(s in DEFAULT_VAL_SUBSETS for s in val_sub):
        val_sub = []
    train_sub = resolve_subsets(root, args.train_subsets, DEFAULT_TRAIN_SUBSETS, exclude=val_sub)
    return val_sub, train_sub


def _pools(root, args, train_sub, val_sub, rcfg, prog):
    """The retargeted ground truth (cached): a loader of the training pool, the training and validation pools."""
    from ..bench.gt_cache import load_gt_pool

    def train_gt(cached_only: bool, progress: bool):
        return load_gt_pool(
            root,
            train_sub,
            args.max_clips,
            cache_dir=args.cache_dir,
            cfg=rcfg,
            progress=progress,
            cached_only=cached_only,
        )

    train_pool = train_gt(args.grow, prog)
    val_pool = (
        load_gt_pool(root, val_sub, args.max_clips, cache_dir=args.cache_dir, cfg=rcfg, progress=prog)
        if val_sub
        else []
    )
    from ..bench.gt_cache import fit_error_lines

    for line in fit_error_lines(train_pool) + fit_error_lines(val_pool, per_clip=True):
        print(line, file=sys.stderr)
    return train_gt, train_pool, val_pool


def _train_config(args, with_init: bool):
    """The network and optimizer settings of the run, from the flags."""
    from ..cues.features import CAM_FEAT_DIM, INIT_FEAT_DIM
    from ..cues.train import TrainConfig

    return TrainConfig(
        steps=args.steps,
        batch=args.batch,
        window=args.window,
        width=args.width,
        blocks=args.blocks,
        heads=args.heads,
        seed=args.seed,
        lr=args.lr,
        alpha_h=args.alpha_kp,
        alpha_tgm=args.alpha_kp,
        stats_windows=args.stats_windows,
        init_feat_dim=INIT_FEAT_DIM if with_init else 0,
        dyn_base=args.dyn_base if with_init else "none",
        schedule=args.schedule,
        cam_feat_dim=CAM_FEAT_DIM if args.camera_stream else 0,
        dyn_frame=args.dyn_frame,
        uncertainty=bool(args.uncertainty),
        init_from=args.init_from or "",
    )


def _stream_flags_error(args, with_init: bool):
    """The message for a --camera-stream / --dyn-frame combination that cannot train, else None."""
    if (args.camera_stream or args.dyn_frame == "stabilised") and not with_init:
        return "train-pva: --camera-stream / --dyn-frame stabilised need --stream init"
    if args.dyn_frame == "stabilised" and not args.camera_stream:
        return "train-pva: --dyn-frame stabilised needs --camera-stream"
    return None


def _regimes(args):
    """``--camera-regimes`` as ``((name, weight), ...)`` (empty: the historic draw), or None (printed) if unknown."""
    regimes: tuple = ()
    if args.camera_regimes:
        from ..bench.scenes import CAMERA_REGIMES, TRAIN_REGIMES

        names = (
            list(TRAIN_REGIMES)
            if args.camera_regimes == "train"
            else [r.strip() for r in args.camera_regimes.split(",") if r.strip()]
        )
        unknown = [r for r in names if r not in CAMERA_REGIMES + ("static", "moving")]
        if unknown:
            print(f"train-pva: unknown camera regime(s) {unknown}; known: {', '.join(CAMERA_REGIMES)}", file=sys.stderr)
            return None
        regimes = tuple((r, 1.0) for r in names)
    return regimes


def _film_banks(args, train_pool, val_pool, wcfg, train_gt):
    """The training film bank and the fixed validation windows (empty without validation clips)."""
    from ..bench.pva_data import FilmBank
    from ..cues.train import VAL_STREAM

    source = FilmBank(
        train_pool,
        args.batch,
        args.seed,
        wcfg,
        films=args.films,
        progress=not args.quiet,
        refresh_pool=(lambda: train_gt(True, False)) if args.grow else None,
    )
    val_w = []
    if val_pool:
        from dataclasses import replace

        vbank = FilmBank(
            val_pool, args.batch, args.seed + VAL_STREAM, replace(wcfg, augment=False), films=2, progress=False
        )
        val_w = vbank.windows(48, 0)
    return source, val_w


def _model_extra(args, train_sub, val_sub, train_pool, val_pool, rcfg) -> dict:
    """What the model file records about its training run (command, data, IK settings, machine)."""
    import os

    import torch

    return {
        "train_command": "htd-refine train-pva " + shlex.join(sys.argv[2:] if len(sys.argv) > 2 else []),
        "train_subsets": train_sub,
        "val_subsets": val_sub,
        "seed": args.seed,
        "max_clips": args.max_clips,
        "train_files": len({g.source for g in train_pool}),
        "val_files": len({g.source for g in val_pool}),
        "train_clips": len(train_pool),
        "train_frames": int(sum(g.num_frames for g in train_pool)),
        "torch": str(torch.__version__),
        "stream": args.stream,
        "ik_iters": rcfg.iters,
        "ik_smooth": rcfg.w_smooth,
        "machine": f"{os.cpu_count()} CPU cores, torch {torch.__version__}, {args.threads} thread(s), "
        f"device {args.device}",
    }


def run(args) -> int:
    from pathlib import Path

    import torch

    from ..bench.pva_data import WindowConfig
    from ..cues.train import train

    _check_paths(args)
    torch.set_num_threads(max(1, args.threads))
    root = Path(args.mocap)
    val_sub, train_sub = _subsets(root, args)
    if not train_sub:
        print(f"train-pva: no training subsets under {root}", file=sys.stderr)
        return 2
    rcfg = retarget_config(args)
    prog = not args.quiet and sys.stderr.isatty()

    train_gt, train_pool, val_pool = _pools(root, args, train_sub, val_sub, rcfg, prog)
    with_init = args.stream == "init"
    cfg = _train_config(args, with_init)
    err = _stream_flags_error(args, with_init)
    if err:
        print(err, file=sys.stderr)
        return 2
    regimes = _regimes(args)
    if regimes is None:
        return 2
    wcfg = WindowConfig(
        window=args.window,
        with_init=with_init,
        regimes=regimes,
        camera_stream=bool(args.camera_stream),
        dyn_frame=args.dyn_frame,
    )
    print(
        f"train-pva: {len(train_pool)} training clips ({sum(g.num_frames for g in train_pool)} frames) from "
        f"{train_sub}; {len(val_pool)} validation clips from {val_sub}; filming each {args.films}x",
        file=sys.stderr,
    )
    source, val_w = _film_banks(args, train_pool, val_pool, wcfg, train_gt)
    d = source.describe()
    print(
        f"train-pva: film bank {d['filmed_frames']} frames in {d['synth_seconds']} s wall "
        f"({d['synth_cpu_seconds']} s CPU); windows are then slices (no synthesis per step)",
        file=sys.stderr,
    )
    extra = _model_extra(args, train_sub, val_sub, train_pool, val_pool, rcfg)
    res = train(
        source,
        val_w,
        cfg,
        Path(args.out),
        ckpt=Path(args.ckpt) if args.ckpt else None,
        resume=Path(args.resume) if args.resume else None,
        ckpt_every=args.ckpt_every,
        extra=extra,
        progress=prog,
        device=args.device,
        stop_after=args.stop_after,
    )
    if res.step < cfg.steps:
        print(f"train-pva: stopped at step {res.step}/{cfg.steps}; continue with --resume {res.ckpt_path}")
    else:
        print(f"train-pva: wrote {res.model_path} after {res.step} steps (checkpoint {res.ckpt_path})")
    return 0
