"""``htd-refine render REFINED.npz [--init INIT.npz | --input HMR_OUTPUT] [--video VIDEO] -o OUT.mp4``."""
from __future__ import annotations

import sys

from .refine import FORMATS

#: ``render --max-frames`` default: 10 minutes at 30 fps, about 20-40 min of CPU at 0.07-0.13 s per frame (issue 22:
#: an hour, 3-4 h at every frame, finishes); clips up to that length render every frame, as before
MAX_RENDER_FRAMES = 18_000


def add_motion_arguments(p) -> None:
    """The motions ``render`` and ``view`` show: the refined file, its initialization, ground truth."""
    p.add_argument(
        "refined", help="refined motion (npz written by `htd-refine refine`; several people where the file holds them)"
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--init", metavar="NPZ", help="the initialization as an npz, drawn in a second colour")
    src.add_argument(
        "--input",
        metavar="HMR_OUTPUT",
        help="the HMR output that was refined (GVHMR, TRAM, WHAM, Human3R), drawn as the initialization",
    )
    p.add_argument("--format", default="auto", choices=FORMATS, help="format of --input (default: detect)")
    p.add_argument("--gt", metavar="NPZ", help="ground truth as an npz (e.g. the demo's gt.npz), drawn in green")


def add_arguments(p) -> None:
    add_motion_arguments(p)
    p.add_argument(
        "--video", metavar="VIDEO", help="the input video (default: a neutral background at the input's resolution)"
    )
    p.add_argument(
        "--video-start",
        type=int,
        default=None,
        metavar="N",
        help="video frame of the motion's first frame (default: the reader's frame indices, else 0 with equal lengths)",
    )
    p.add_argument("-o", "--out", required=True, help="output MP4 (H.264)")
    p.add_argument(
        "--joint",
        default="left_ankle",
        help="SMPL joint whose speed/acceleration is traced under the frames (default left_ankle)",
    )
    p.add_argument("--no-trace", action="store_true", help="no speed/acceleration strip")
    p.add_argument("--no-keypoints", action="store_true", help="do not draw the 2D keypoints")
    p.add_argument(
        "--scale", type=float, default=1.0, help="output scale relative to the input video (e.g. 0.5 for a quick look)"
    )
    p.add_argument("--crf", type=int, default=20, help="x264 quality, lower = better (default 20)")
    p.add_argument("--preset", default="veryfast", help="x264 speed preset (default veryfast)")
    p.add_argument("--init-label", default=None, help="legend text of the initialization (default: its format)")
    p.add_argument(
        "--range",
        default=None,
        metavar="A:B",
        help="only the input's frames A..B-1 (either may be left out): render a long motion in pages",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--body",
        default="mesh",
        choices=("mesh", "capsules"),
        help="world view: the skinned body (default) or capsules",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=MAX_RENDER_FRAMES,
        metavar="N",
        help=f"draw at most N frames (default {MAX_RENDER_FRAMES:,}: 10 minutes at 30 fps); a longer motion is "
        "decimated to every k-th frame, written at fps/k (real time kept); 0: every frame",
    )


def load_motions(path, kind: str, label: str):
    """All people of an npz as :class:`~htd_refine.viz.scene.Motion` (several where the file holds several)."""
    from ..viz.scene import motion_from_sequence

    try:
        from ..io.people import load_people  # multi-person layout (H5); a single-person npz gives one
    except ImportError:
        load_people = None
    if load_people is not None:
        seqs = load_people(path)
    else:
        from ..io.npz import load_sequence_npz

        seqs = [load_sequence_npz(path)]
    return [motion_from_sequence(s, kind, label=label, person=i) for i, s in enumerate(seqs)]


def load_init(args, people: int = 1) -> list:
    """The initialization from ``--init NPZ`` or ``--input HMR_OUTPUT`` (none: an empty list).

    people: how many people the refined file holds; with several, every track of the HMR output is read.
    """
    from ..viz.scene import motion_from_sequence

    if args.init:
        return load_motions(args.init, "init", args.init_label or "initialization")
    if args.input:
        from ..io.readers import read_input

        seqs = None
        if people > 1:
            try:
                from ..io.people import load_people

                seqs = load_people(args.input)
            except ImportError:
                seqs = None
        seqs = seqs or [read_input(args.input, format=args.format)]
        names = {"gvhmr": "GVHMR", "tram": "TRAM", "wham": "WHAM", "human3r": "Human3R"}
        label = args.init_label or f"{names.get(seqs[0].meta.get('format'), 'HMR')} (init)"
        return [motion_from_sequence(s, "init", label=label, person=i) for i, s in enumerate(seqs)]
    return []


def check_timeline_of(args, gt, init, refined) -> None:
    """Each file's motions, then all together, span a timeline of sane length (before any allocation)."""
    from ..viz.scene import check_timeline

    for path, ms in ((args.refined, refined), (args.init or args.input, init), (args.gt, gt)):
        check_timeline(ms, path)
    check_timeline(
        gt + init + refined, ", ".join(str(p) for p in (args.refined, args.init or args.input, args.gt) if p)
    )


def align_frames(refined, init):
    """Give a single refined motion the video frame indices the HMR reader found (tracks that start late)."""
    import dataclasses

    if init and len(refined) == 1 and len(init[0].frames) == refined[0].num_frames:
        return [dataclasses.replace(refined[0], frames=init[0].frames)]
    return refined


def _range(text):
    """``--range A:B`` → (A or None, B or None)."""
    from ..core.errors import InputError

    if text is None:
        return None
    try:
        a, b = str(text).split(":")
        return (int(a) if a.strip() else None, int(b) if b.strip() else None)
    except ValueError:
        raise InputError(f"--range {text!r}: expected A:B video frames (e.g. 0:9000 or 9000:)") from None


def run(args) -> int:
    import warnings

    from ..core.errors import InputError
    from ..io.atomic import check_outputs
    from ..io.video import open_video
    from ..viz.render import RenderOptions, render_video

    out = check_outputs(args, [("-o", args.out)])[0]
    from ..conventions import SMPL_JOINT_NAMES

    if not args.no_trace and args.joint not in SMPL_JOINT_NAMES:
        raise InputError(f"--joint {args.joint!r}: unknown joint; expected one of {', '.join(SMPL_JOINT_NAMES)}")
    if args.max_frames < 0:
        raise InputError(f"--max-frames must be 0 (every frame) or more, got {args.max_frames}")
    if args.scale <= 0 or args.scale > 4:
        raise InputError(f"--scale must be in (0, 4], got {args.scale}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no 'fps'/'camera' warnings: render draws what the file holds
        refined = load_motions(args.refined, "refined", "HTD-Refine")
        init = load_init(args, people=len(refined))
        gt = load_motions(args.gt, "gt", "ground truth") if args.gt else []
    # A reader that knows the video frame of each motion frame (a track that starts late) lets the video be longer.
    explicit = bool(init) and args.input is not None and init[0].frames.tolist() != list(range(len(init[0].frames)))
    refined = align_frames(refined, init)
    check_timeline_of(args, gt, init, refined)
    from ..viz.render import check_output_size

    # the first motion drawn sets the frame size: refused before anything is allocated
    path, first = next(
        (p, ms[0]) for p, ms in ((args.gt, gt), (args.init or args.input, init), (args.refined, refined)) if ms
    )
    check_output_size(first.image_size, args.scale, not args.no_trace, path)
    motions = gt + init + refined
    if getattr(args, "range", None):
        from ..viz.scene import frame_range

        try:
            motions = frame_range(motions, *_range(args.range))
        except ValueError as e:
            raise InputError(f"{args.refined}: {e}") from None
        explicit = True
    video = open_video(args.video) if args.video else None
    opts = RenderOptions(
        joint=None if args.no_trace else args.joint,
        scale=args.scale,
        crf=args.crf,
        preset=args.preset,
        keypoints=not args.no_keypoints,
        progress=not args.quiet,
        body=args.body,
        max_frames=args.max_frames,
    )
    stats = render_video(
        out, motions, video=video, video_start=args.video_start or 0, options=opts, explicit_mapping=explicit
    )
    print(f"wrote {out}: {stats.summary()}", file=sys.stdout)
    return 0
