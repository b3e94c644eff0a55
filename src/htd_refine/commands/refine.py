"""``htd-refine refine INPUT -o OUT.npz``: the main job."""
from __future__ import annotations

import argparse
import sys

FORMATS = ("auto", "gvhmr", "tram", "wham", "human3r", "npz")


def add_body_arguments(p) -> None:
    p.add_argument("--body", default="skeleton", choices=("skeleton", "smpl", "smplh", "smplx"),
                   help="body model: the open skeleton (default) or an SMPL-family model file given with --body-model")
    p.add_argument("--body-model", metavar="PATH", help="SMPL/SMPL-H/SMPL-X model file (.npz or .pkl)")
    p.add_argument("--coco-regressor", metavar="PATH", help="(17,V) COCO-17 joint regressor for SMPL bodies")


def add_runtime_arguments(p) -> None:
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda, cuda:1, ...)")
    p.add_argument("--threads", type=int, default=1,
                   help="CPU threads for torch (default 1: the lm solver runs its many small steps on one thread; "
                        "on our 2-core machine 1,000 frames took 3.3 s with 1 thread and 3.35 s with 2, and more threads "
                        "were several times slower when other jobs ran; benchmarks/refine_speed.py)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def apply_runtime(args) -> None:
    import torch

    from ..core.device import check_device

    check_device(args.device)  # a clean error for --device cudaX / cuda without CUDA, before any work
    if args.threads and args.threads > 0:
        torch.set_num_threads(args.threads)


def add_input_arguments(p) -> None:
    p.add_argument("input", help="HMR output (GVHMR hmr4d_results.pt, TRAM folder, WHAM pkl, Human3R folder) or npz")
    p.add_argument("--format", default="auto", choices=FORMATS, help="input format (default: detect)")
    p.add_argument("--track", type=track_arg, default=None,
                   help="person/track id (default: the longest track); 'all' (refine, export): every track, in one world")
    p.add_argument("--fps", type=float, default=None, help="override the input's frame rate")
    p.add_argument("--orig-size", type=int, nargs=2, metavar=("W", "H"), default=None,
                   help="original video size in pixels (Human3R writes intrinsics at its resized input)")
    p.add_argument("--long-gaps", default="longest", choices=("longest", "refuse"),
                   help="frame gaps > 5 frames: keep the longest gap-free segment (default) or refuse")


def add_arguments(p) -> None:
    add_input_arguments(p)
    p.add_argument("-o", "--out", required=True, help="output npz (refined parameters + world joints)")
    p.add_argument("--cues", default="auto",
                   help="auto (PVA-Net on the input's 2D keypoints, else the keypoints alone), pva, none, or a cues npz")
    p.add_argument("--pva-model", metavar="PATH", help="PVA-Net checkpoint (default: the shipped model)")
    p.add_argument("--iters", type=int, default=1500,
                   help="Adam iterations with --solver adam (paper: 1500); 0 = no optimisation (either solver)")
    p.add_argument("--solver", default="lm", choices=("adam", "lm"),
                   help="lm (default): banded Gauss-Newton/Levenberg-Marquardt run to convergence, same energy, "
                        "~15x faster (docs/optimizer.md); adam: the paper's 1,500-step schedule")
    p.add_argument("--no-postproc", action="store_true", help="skip the contact post-processing and IK")
    p.add_argument("--wo-vel", action="store_true", help="ablation: drop the velocity term E_V")
    p.add_argument("--wo-acc", action="store_true", help="ablation: drop the acceleration term E_A")
    p.add_argument("--wo-vel-acc", action="store_true", help="ablation: drop E_V and E_A (2D keypoints only)")
    p.add_argument("--no-scale-calibration", action="store_true", help="skip the camera scale calibration")
    p.add_argument("--camera-smoothing", type=_camera_smoothing, default="auto", metavar="auto|SIGMA",
                   help="low-pass the input camera over time: auto (default) smooths only a camera recovered from the "
                        "HMR's roots (GVHMR, WHAM; sigma 3 frames) and leaves a given one (TRAM, Human3R, npz, --camera) "
                        "untouched; a number forces that Gaussian sigma in frames, 0 = off")
    p.add_argument("--camera-refine", choices=("auto", "on", "off"), default="auto",
                   help="refine the camera's per-frame translation jointly with the body: auto (default) only for a "
                        "camera recovered from the HMR's roots that moves (a given or tripod camera is kept bit for bit)")
    p.add_argument("--camera", metavar="FILE", default=None,
                   help="take the camera trajectory from another method (a TRAM camera.npy, or an npz with R_w2c/t_w2c[/K]) "
                        "and re-express the world motion in its world through the input's in-camera motion "
                        "(as the paper evaluates GVHMR with TRAM's camera); scale calibration then reconciles the layouts")
    p.add_argument("--ground", type=_ground_arg, default="auto", metavar="auto|none|y=H",
                   help="ground for the feet: auto (default: a robust plane fit to the planted feet; a motion without "
                        "contact keeps its feet as they are), none, or y=H (a level ground at H metres); planted feet are "
                        "put on it and no foot point goes below it (docs/optimizer.md)")
    p.add_argument("--report", metavar="JSON", help="write energies, history, timings")
    p.add_argument("--stream", action="store_true",
                   help="replay the input through the bounded-latency streaming refiner (sliding windows, the lm solver; "
                        "docs/batch.md)")
    p.add_argument("--window", type=_window_arg, default="auto", metavar="auto|off|N",
                   help="offline refinement in overlapping windows of N frames solved in turn, memory bounded by one "
                        "window: auto (default) solves up to 1,500 frames as one piece and longer inputs in windows of "
                        "1,000; off: one piece (refused before any work when it cannot fit in memory)")
    p.add_argument("--latency", type=float, default=1.0, metavar="SECONDS",
                   help="--stream: seconds between a frame's arrival and its refined output (default 1.0)")
    try:  # ``batch`` reuses these options and has its own --force
        p.add_argument("--force", action="store_true", help="allow -o/--report to replace an input file of this command")
    except argparse.ArgumentError:
        pass
    from .keypoints import add_video_arguments

    add_video_arguments(p)
    add_runtime_arguments(p)
    add_body_arguments(p)


def _camera_smoothing(value):
    import argparse

    from ..optim.camera import parse_camera_smoothing

    try:
        return parse_camera_smoothing(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _window_arg(value):
    from ..optim.windowed import parse_window

    try:
        return parse_window(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _ground_arg(value):
    """``--ground``: "auto", None (none) or a level height in metres (y=H)."""
    import argparse

    from ..metrics.feet import parse_ground

    try:
        g = parse_ground(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return g if g is None or g == "auto" else g.height


def track_arg(value):
    """``--track``: an integer id or ``all``."""
    import argparse

    if str(value).strip().lower() == "all":
        return "all"
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--track must be an integer id or 'all', got {value!r}") from None


def all_tracks(args) -> bool:
    return getattr(args, "track", None) == "all"


def read_any(args):
    """Read the input named by the parsed ``args`` (see :func:`add_input_arguments`) into a MotionSequence."""
    from ..io.readers import read_input

    return read_input(args.input, format=args.format, track=args.track, fps=args.fps,
                      image_size=tuple(args.orig_size) if args.orig_size else None, long_gaps=args.long_gaps)


def make_body_from_args(args, family: str):
    from ..body import make_body

    kw = {}
    if args.body != "skeleton" and args.coco_regressor:
        kw["coco_regressor"] = args.coco_regressor
    body = make_body(args.body, family=family if args.body == "skeleton" else args.body, model_path=args.body_model, **kw)
    return body.to(args.device)


def resolve_cues(spec: str, seq, args, body=None):
    """Cues for a sequence from ``--cues``: auto | pva | none | path of a cues npz."""
    from ..cues.cues import Cues, cues_from_sequence, load_cues_npz

    if spec == "none":
        return Cues(fps=seq.fps), "none"
    if spec in ("auto", "pva"):
        if seq.kp2d is not None:
            try:
                from ..cues.predict import predict_cues

                return predict_cues(seq, model_path=getattr(args, "pva_model", None), device=args.device,
                                    body=body), "pva"
            except (ImportError, FileNotFoundError) as e:
                if spec == "pva":
                    raise
                print(f"note: PVA-Net unavailable ({e}); using the input's 2D keypoints without vel/acc", file=sys.stderr)
            return cues_from_sequence(seq), "kp2d"
        if spec == "pva":
            from ..core.errors import InputError

            raise InputError(f"{seq.meta.get('source', 'input')}: --cues pva needs 2D keypoints in the input (field 'kp2d')")
        hint = ("the person was not found in --video" if getattr(args, "video", None)
                else "pass --video VIDEO to detect keypoints in the input's video")
        print("note: the input has no 2D keypoints and no cues were given; refining with smoothness terms only "
              f"({hint})", file=sys.stderr)
        return Cues(fps=seq.fps), "none"
    return load_cues_npz(spec), "file"


def config_from_args(args):
    """The :class:`~htd_refine.optim.RefineConfig` the parsed ``args`` ask for (one person or ``--track all``)."""
    import torch

    from ..optim import RefineConfig
    from ..optim.postproc import PostprocConfig

    return RefineConfig(
        postproc_config=PostprocConfig(ground=getattr(args, "ground", "auto")),
        iters=args.iters,
        solver=getattr(args, "solver", "lm"),
        postproc=not args.no_postproc,
        use_vel=not (args.wo_vel or args.wo_vel_acc),
        use_acc=not (args.wo_acc or args.wo_vel_acc),
        scale_calibration=not args.no_scale_calibration,
        camera_smoothing=getattr(args, "camera_smoothing", "auto"),
        camera_refine=getattr(args, "camera_refine", "auto"),
        device=torch.device(args.device),
        progress=not args.quiet,
    )


def ground_fields(ground: "dict | None", feet, fps: float) -> dict:
    """npz fields of the ground (``ground_height`` m, ``ground_normal`` (3,), ``ground_method``, ``ground_used``):
    the post-processing's; without one (``--no-postproc``) a fit to the output's feet, not used; none with ``--ground none``."""
    import numpy as np

    if not ground:
        from ..metrics.feet import fit_ground

        ground = {**fit_ground(np.asarray(feet, np.float64), fps).as_dict(), "used": False}
    if ground.get("method") == "none":
        return {"ground_method": np.str_("none"), "ground_used": np.bool_(False)}
    return {"ground_height": np.float64(ground["height_m"]), "ground_normal": np.asarray(ground["normal"], np.float64),
            "ground_method": np.str_(ground["method"]), "ground_used": np.bool_(ground.get("used", False))}


def feet_report(init_feet, refined_feet, fps: float) -> dict:
    """Feet metrics (htd_refine.metrics.feet) of the input and of the result, against the input (no GT here):
    the ground is a fit to the input's planted feet, pops count refined foot points faster than 0.2 m/s where the
    input's are slower than 0.1 m/s."""
    import numpy as np

    from ..metrics.feet import feet_metrics, fit_ground

    f0, f1 = np.asarray(init_feet, np.float64), np.asarray(refined_feet, np.float64)
    g = fit_ground(f0, fps)
    clean = lambda d: {k: (float(v) if np.isfinite(v) else None) for k, v in d.items()}  # noqa: E731
    return {"reference": "input", "ground": g.as_dict(), "input": clean(feet_metrics(f0, f0, g, fps)),
            "refined": clean(feet_metrics(f1, f0, g, fps))}


def precheck_outputs(args) -> None:
    """Refuse unusable ``-o``/``--report`` paths and a bad ``--device``/``--pva-model`` before any reading or refining.

    ``-o`` and ``--report`` must be writable files, different from each other and (unless
    ``--force``) from every input of the command (:func:`htd_refine.io.atomic.check_outputs`).
    """
    from ..core.device import check_device
    from ..io.atomic import check_outputs

    shipped = []
    if getattr(args, "cues", None) in ("auto", "pva") and not getattr(args, "pva_model", None):
        from ..cues.predict import shipped_model_path

        shipped = [shipped_model_path()]  # the default PVA-Net is an input too
    check_outputs(args, [("-o", args.out), ("--report", getattr(args, "report", None))], extra_inputs=shipped)
    lat = getattr(args, "latency", 1.0)
    if getattr(args, "stream", False) and not (lat > 0 and lat < float("inf")):  # NaN fails both
        from ..core.errors import InputError

        raise InputError(f"--latency {lat}: must be a positive number of seconds")
    check_device(args.device)
    if getattr(args, "pva_model", None):
        from ..cues.pva.checkpoint import check_model_file  # builds the network it describes (meta device first)

        check_model_file(args.pva_model)


def run(args, summary: "dict | None" = None) -> int:
    """Refine ``args.input`` into ``args.out``; ``summary`` (if given) receives the report (``htd-refine batch`` reuses this)."""
    import numpy as np
    import torch

    from ..body import pose_sequence
    from ..io.atomic import atomic_group, save_json
    from ..io.npz import save_sequence_npz
    precheck_outputs(args)
    if all_tracks(args):  # every person in one world: htd_refine.optim.multi
        from .refine_people import run_all_tracks

        return run_all_tracks(args, summary)
    apply_runtime(args)
    seq = read_any(args)
    window = getattr(args, "window", "auto")
    if not getattr(args, "stream", False):  # a one-piece solve that cannot fit is refused before any work
        from ..optim.windowed import check_fits

        check_fits(seq.num_frames, window, getattr(args, "solver", "lm"), str(args.input))
    body = make_body_from_args(args, seq.family)
    if getattr(args, "camera", None):
        from ..io.camera_file import load_camera_file, rebase_on_camera
        from ..body.betas import rest_pelvis

        seq = rebase_on_camera(seq, load_camera_file(args.camera), rest_pelvis(body, seq.betas))
    from .keypoints import describe, video_keypoints

    seq, kp_info = video_keypoints(seq, args, body)
    from ..optim.shape import shape_fields, shape_for_input

    seq, shape_msg = shape_for_input(seq, body)  # betas the body cannot use: the subject's shape from the keypoints
    cues, cue_kind = resolve_cues(args.cues, seq, args, body)
    cfg = config_from_args(args)
    if getattr(args, "stream", False):  # bounded latency: htd_refine.optim.streaming (PVA-Net per window)
        from dataclasses import replace as _replace

        from ..optim.streaming import replay_result

        result = replay_result(seq, body, "pva" if cue_kind == "pva" else cues, _replace(cfg, solver="lm", progress=False),
                               latency_s=args.latency, pva_model=getattr(args, "pva_model", None))
        if cfg.guard:  # the whole stream judged against the input (optim/guard.py)
            from ..optim.guard import guard_result

            result = guard_result(seq, body, cues, result, _replace(cfg, progress=False))
    else:
        from ..optim.windowed import refine_windowed

        result = refine_windowed(seq, body, cues, cfg, window=window)  # one piece (refine()) up to 1,500 frames
    out = pose_sequence(body, result.sequence)
    from ..io.validate import check_finite_output

    rs = result.sequence  # nothing non-finite is ever written (exit 2 instead, naming -o and the field)
    check_finite_output(args.out, "refined motion", global_orient=rs.global_orient, body_pose=rs.body_pose,
                        transl=rs.transl, R_w2c=rs.R_w2c, t_w2c=rs.t_w2c, K=rs.K, betas=rs.betas,
                        joints_world=out.joints, feet_world=out.feet)
    if args.report:
        rep = result.report()
        rep.update(input=str(args.input), cues=cue_kind, body=args.body, keypoints=kp_info, shape=seq.meta.get("shape"),
                   feet=feet_report(pose_sequence(body, seq).feet.cpu().numpy(), out.feet.cpu().numpy(), seq.fps))
    with atomic_group():  # -o and --report replace their targets together, or neither does (a full disk)
        save_sequence_npz(args.out, result.sequence, joints_world=out.joints.cpu().numpy(),
                          coco17_world=out.coco17.cpu().numpy(), feet_world=out.feet.cpu().numpy(),
                          camera_source=np.str_(result.camera.get("camera_source", "")),
                          camera_smoothing_sigma_frames=np.float64(result.camera.get("camera_smoothing_sigma_frames", 0.0)),
                          **ground_fields(result.contact.get("ground"), out.feet.cpu().numpy(), seq.fps),
                          **shape_fields(seq),
                          guard_status=np.str_(result.guard.get("status", "off")),
                          **({"camera_file": np.str_(result.camera["camera_file"])} if result.camera.get("camera_file") else {}))
        if args.report:
            save_json(args.report, rep)
    print(f"wrote {args.out} ({seq.num_frames} frames, cues: {cue_kind}, {result.wall_time_s:.1f} s)")
    from ..optim.guard import warning_line

    warn = warning_line(result.guard, str(args.input))
    if warn:  # the exit code stays 0: what was written is valid (docs/optimizer.md, "Result guard")
        print(warn, file=sys.stderr)
    print(describe(kp_info))
    if shape_msg:
        print(shape_msg)
    g = result.contact.get("ground") or {}
    if g.get("method") not in (None, "none"):
        print(f"ground: {g['method']}, height {g['height_m']:.3f} m, tilt {g['tilt_deg']:.1f} deg"
              + ("" if g.get("used") else " (not used: no planted foot)"))
    cam = result.camera
    print(f"camera: {cam.get('camera_source', '?')}" + (f" from {cam['camera_file']}" if cam.get("camera_file") else "")
          + f"; smoothing {cam.get('camera_smoothing', '?')}: "
          + (f"sigma {cam['camera_smoothing_sigma_frames']:g} frames" if cam.get("camera_smoothing_sigma_frames") else "untouched"))
    if args.report:
        print(f"wrote {args.report}")
    if summary is not None:
        summary.update(report=result.report(), cues=cue_kind, frames=seq.num_frames, keypoints=kp_info,
                       shape=seq.meta.get("shape"),
                       status=result.guard.get("status", "off"))  # the result guard's verdict (batch: refine_status)
    return 0
