"""``htd-refine refine INPUT -o OUT.npz``: the main job.

This module holds the options (shared with ``batch``, ``export``, ``inspect``, ...) and the
printing; the work is :func:`htd_refine.pipeline.refine_file` on the job the options describe.
"""
from __future__ import annotations

import argparse
import sys

FORMATS = ("auto", "gvhmr", "tram", "wham", "human3r", "npz")


def add_body_arguments(p) -> None:
    p.add_argument("--body", default="skeleton", choices=("skeleton", "smpl", "smplh", "smplx"),
                   help="body model: the open skeleton (default) or an SMPL-family model file given with --body-model")
    p.add_argument("--body-model", metavar="PATH", help="SMPL/SMPL-H/SMPL-X model file (.npz or .pkl)")
    p.add_argument("--coco-regressor", metavar="PATH", help="(17,V) COCO-17 joint regressor for SMPL bodies")


def add_height_argument(p) -> None:
    from ..core.stature import HEIGHT_RANGE_M

    lo, hi = HEIGHT_RANGE_M
    p.add_argument("--height", type=_height_arg, default=None, metavar="M",
                   help=f"the subject's standing height in metres ({lo}-{hi}): the body's stature is fixed to it, the "
                        "other shape directions still come from the 2D keypoints (with --track all: every track's; "
                        "default: the whole shape from the keypoints where the input's shape cannot be used)")


def add_runtime_arguments(p) -> None:
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda, cuda:1, ...)")
    p.add_argument(
        "--threads",
        type=threads_arg,
        default="auto",
        metavar="auto|N",
        help="CPU threads (default auto: torch on one thread, since the lm solver runs many small steps, and the "
        "solver's factorisation, assembly and energies split into two halves of frames, one per core, where the "
        "process may run on two or more cores and one looks free (load average); batch items one thread each). "
        "N: torch's threads, and 2 or more also run the "
        "two halves at once. The halves are chosen by length, not by the thread count, so every setting gives the "
        "same answer bit for bit (docs/long.md, round 10)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def threads_arg(value: str):
    """``--threads``: ``auto`` or a positive integer."""
    if value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected auto or a positive integer, got {value!r}")
    return n


def apply_runtime(args) -> None:
    """``--device`` checked and ``--threads`` set (:func:`htd_refine.pipeline.steps.apply_runtime`)."""
    from ..pipeline.options import RuntimeOptions
    from ..pipeline.steps import apply_runtime as _apply

    _apply(RuntimeOptions(device=args.device, threads=args.threads))


def add_input_arguments(p) -> None:
    p.add_argument("input", help="HMR output (GVHMR hmr4d_results.pt, TRAM folder, WHAM pkl, Human3R folder) or npz")
    p.add_argument("--format", default="auto", choices=FORMATS, help="input format (default: detect)")
    p.add_argument(
        "--track",
        type=track_arg,
        default=None,
        help="person/track id (default: the longest track); 'all' (refine, export): every track, in one world",
    )
    p.add_argument("--fps", type=float, default=None, help="override the input's frame rate")
    p.add_argument(
        "--orig-size",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        default=None,
        help="original video size in pixels (Human3R writes intrinsics at its resized input)",
    )
    p.add_argument(
        "--long-gaps",
        default="longest",
        choices=("longest", "refuse"),
        help="frame gaps > 5 frames: keep the longest gap-free segment (default) or refuse",
    )


def _add_solver_arguments(p) -> None:
    """The optimiser, its iterations and the ablation / skip switches."""
    p.add_argument(
        "--iters",
        type=int,
        default=1500,
        help="Adam iterations with --solver adam (paper: 1500); 0 = no optimisation (either solver)",
    )
    p.add_argument(
        "--solver",
        default="lm",
        choices=("adam", "lm"),
        help="lm (default): banded Gauss-Newton/Levenberg-Marquardt run to convergence, same energy, "
        "~15x faster (docs/optimizer.md); adam: the paper's 1,500-step schedule",
    )
    p.add_argument("--no-postproc", action="store_true", help="skip the contact post-processing and IK")
    from ..pipeline.options import CONTACT_MODES

    p.add_argument("--contact-energy", nargs="?", const="on", choices=CONTACT_MODES, default=None,
                   help="opt-in: the soft contact / ground term in the LM energy (planted feet held, none below "
                        "the ground; halves pops on the benchmark, real demos' reprojection within 1 %%; 1.4x the "
                        "refine's time on the benchmark: docs/optimizer.md); 'velocity': its velocity part alone "
                        "(planted feet held, no ground part, one solve); a bare flag is 'on'. LM solver only")
    p.add_argument("--wo-vel", action="store_true", help="ablation: drop the velocity term E_V")
    p.add_argument("--wo-acc", action="store_true", help="ablation: drop the acceleration term E_A")
    p.add_argument("--wo-vel-acc", action="store_true", help="ablation: drop E_V and E_A (2D keypoints only)")
    p.add_argument("--no-scale-calibration", action="store_true", help="skip the camera scale calibration")


def _add_camera_and_ground_arguments(p) -> None:
    """How the input camera is smoothed, refined or replaced, and the ground for the feet."""
    p.add_argument(
        "--camera-smoothing",
        type=_camera_smoothing,
        default="auto",
        metavar="auto|SIGMA",
        help="low-pass the input camera over time: auto (default) smooths only a camera recovered from the "
        "HMR's roots (GVHMR, WHAM; sigma 3 frames) and leaves a given one (TRAM, Human3R, npz, --camera) "
        "untouched; a number forces that Gaussian sigma in frames, 0 = off",
    )
    p.add_argument(
        "--camera-refine",
        choices=("auto", "on", "off"),
        default="auto",
        help="refine the camera's per-frame translation jointly with the body: auto (default) only for a "
        "camera recovered from the HMR's roots that moves (a given or tripod camera is kept bit for bit)",
    )
    p.add_argument(
        "--camera",
        metavar="FILE",
        default=None,
        help="take the camera trajectory from another method (a TRAM camera.npy, or an npz with R_w2c/t_w2c[/K]) "
        "and re-express the world motion in its world through the input's in-camera motion "
        "(as the paper evaluates GVHMR with TRAM's camera); scale calibration then reconciles the layouts",
    )
    p.add_argument(
        "--ground",
        type=_ground_arg,
        default="auto",
        metavar="auto|none|y=H",
        help="ground for the feet: auto (default: a robust plane fit to the planted feet; a motion without "
        "contact keeps its feet as they are), none, or y=H (a level ground at H metres); planted feet are "
        "put on it and no foot point goes below it (docs/optimizer.md); with a given camera (not recovered from "
        "the roots) y=H also measures the subject's size where the body shape is estimated (docs/results.md)",
    )


def _add_window_arguments(p) -> None:
    """Streaming and windowed refinement (--stream, --window, --latency)."""
    p.add_argument(
        "--stream",
        action="store_true",
        help="replay the input through the bounded-latency streaming refiner (sliding windows, the lm solver; "
        "docs/batch.md)",
    )
    p.add_argument(
        "--window",
        type=_window_arg,
        default="auto",
        metavar="auto|off|N",
        help="offline refinement in overlapping windows of N frames solved in turn, memory bounded by one "
        "window: auto (default) solves up to 1,500 frames as one piece and longer inputs in windows of "
        "1,000; off: one piece (refused before any work when it cannot fit in memory)",
    )
    p.add_argument(
        "--latency",
        type=float,
        default=None,
        metavar="SECONDS",
        help="--stream: seconds between a frame's arrival and its refined output (default 1.0; refused without "
        "--stream)",
    )


def add_arguments(p) -> None:
    add_input_arguments(p)
    p.add_argument("-o", "--out", required=True, help="output npz (refined parameters + world joints)")
    p.add_argument(
        "--cues",
        type=_cues_arg,
        default="auto",
        help="auto (PVA-Net on the input's 2D keypoints, else the keypoints alone), pva, none, or a cues npz",
    )
    p.add_argument("--pva-model", metavar="PATH", help="PVA-Net checkpoint (default: the shipped model)")
    from ..core.cue_gates import CUE_GATES, DEFAULT_CUE_GATE

    p.add_argument("--cue-gate", choices=CUE_GATES, default=None,  # None: not given (pipeline.seams.check_given)
                   help="gates on PVA-Net's vel/acc weights (docs/pva.md): calibrated (default) = consistent's "
                        "camera part times the weights of the cues' error model, fitted and calibrated on clips the "
                        "benchmark never uses; consistent = adaptive and "
                        "each joint-frame's acceleration weight lowered where it disagrees with the change of the "
                        "cue's own velocity; adaptive = "
                        "full-share for a smooth init (high-passed acceleration <= 50 m/s^2), camera for a rough one, "
                        "a cut under 2 %% ignored; camera = a camera-frame model's acceleration weighted down by the "
                        "share of the camera's own acceleration its cue misses beyond the cue's own error (1 on a "
                        "tripod and under gentle shake); full-share = as if it missed all of it, no tolerance; "
                        "all = camera and also by how well the cues explain the keypoints' motion; off = none. Refused "
                        f"with --cues none or a cues file (no PVA-Net cues to gate; default {DEFAULT_CUE_GATE})")
    _add_solver_arguments(p)
    _add_camera_and_ground_arguments(p)
    p.add_argument("--report", metavar="JSON", help="write energies, history, timings")
    _add_window_arguments(p)
    try:  # ``batch`` reuses these options and has its own --force
        p.add_argument(
            "--force", action="store_true", help="allow -o/--report to replace an input file of this command"
        )
    except argparse.ArgumentError:
        pass
    from .keypoints import add_video_arguments

    add_video_arguments(p)
    add_runtime_arguments(p)
    add_body_arguments(p)
    add_height_argument(p)


def _camera_smoothing(value):
    import argparse

    from ..optim.camera import parse_camera_smoothing

    try:
        return parse_camera_smoothing(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _height_arg(value):
    from ..core.stature import check_height

    try:
        return check_height(value, "--height")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _window_arg(value):
    from ..optim.windowed import parse_window

    try:
        return parse_window(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _cues_arg(value):
    """``--cues``: auto, pva, none, or an existing cues npz (a mistyped mode is named as the flag's, not a file's)."""
    import argparse
    from pathlib import Path

    if value in ("auto", "pva", "none") or Path(value).is_file():
        return value
    raise argparse.ArgumentTypeError(f"--cues {value!r}: expected auto, pva, none or a cues .npz file (no such file)")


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
    from ..pipeline.options import options_from_cli
    from ..pipeline.steps import read_sequence

    return read_sequence(args.input, options_from_cli(vars(args)).read)


def config_from_args(args):
    """The :class:`~htd_refine.optim.RefineConfig` the parsed ``args`` ask for (built by
    :func:`htd_refine.pipeline.steps.refine_config`)."""
    from ..pipeline.options import options_from_cli
    from ..pipeline.steps import refine_config

    return refine_config(options_from_cli(vars(args)))


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def run(args) -> int:
    """Refine ``args.input`` into ``args.out``: parsed options -> :class:`~htd_refine.pipeline.RefineJob` ->
    :func:`~htd_refine.pipeline.refine_file` -> the lines below."""
    from ..pipeline.options import job_from_cli
    from ..pipeline.run import refine_file

    res = refine_file(job_from_cli(vars(args)), log=_stderr)
    if res.all_tracks:
        print_tracks(res, args.out)
    else:
        print_one(res, args.out)
    if args.report:
        print(f"wrote {args.report}")
    return 0


def print_one(res, out) -> None:
    """What ``refine`` prints for one person (stdout; the guard's warning on stderr)."""
    from .keypoints import describe

    p = res.people[0]
    print(f"wrote {out} ({p.input.num_frames} frames, cues: {p.cues}, {res.wall_time_s:.1f} s)")
    if p.warning:  # the exit code stays 0: what was written is valid (docs/optimizer.md, "Result guard")
        print(p.warning, file=sys.stderr)
    print(describe(p.keypoints))
    if p.shape_note:
        print(p.shape_note)
    g = p.ground or {}
    if g.get("method") not in (None, "none"):
        print(
            f"ground: {g['method']}, height {g['height_m']:.3f} m, tilt {g['tilt_deg']:.1f} deg"
            + ("" if g.get("used") else " (not used: no planted foot)")
        )
    print(res.camera.describe())


def print_tracks(res, out) -> None:
    """What ``refine --track all`` prints (stdout; the guard's warnings on stderr)."""
    from .keypoints import describe

    for p in res.people:
        if p.shape_note:
            print(f"  track {p.input.meta.get('track')}: {p.shape_note}")
    print(
        f"wrote {out} ({len(res.people)} people, {res.camera.frames} camera frames, one shared camera, "
        f"scale {res.scale:.4f}, {res.wall_time_s:.1f} s)"
    )
    for p in res.people:
        print(f"  track {p.track}: {p.sequence.num_frames} frames, cues: {p.cues}; {describe(p.keypoints)}")
        if p.warning:
            print(p.warning, file=sys.stderr)
