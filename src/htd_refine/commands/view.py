"""``htd-refine view REFINED.npz [--init INIT.npz | --input HMR_OUTPUT] [--gt GT.npz] -o view.html``."""
from __future__ import annotations

from pathlib import Path

from .render import _range, add_motion_arguments, align_frames, check_timeline_of


def add_arguments(p) -> None:
    add_motion_arguments(p)
    p.add_argument("-o", "--out", required=True, help="output HTML file (self-contained, opens offline)")
    p.add_argument(
        "--joint",
        default="left_ankle",
        help="joint plotted first (default left_ankle; any SMPL joint can be picked in the page)",
    )
    p.add_argument("--title", default=None, help="page title (default: the refined file's name)")
    p.add_argument("--init-label", default=None, help="legend text of the initialization")
    p.add_argument(
        "--range",
        default=None,
        metavar="A:B",
        help="only video frames A..B-1 (either may be left out), to page through a long motion at full rate",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=None,
        metavar="N",
        help="decimate to every k-th frame when more than N frames are shown (default 9000: 5 min at 30 fps)",
    )
    p.add_argument(
        "--body",
        default="mesh",
        choices=("mesh", "capsules"),
        help="draw the skinned body (default; a toggle in the page switches to capsules) or capsules only",
    )


def run(args) -> int:
    import warnings

    from ..conventions import SMPL_JOINT_NAMES
    from ..core.errors import InputError
    from ..io.atomic import check_outputs
    from ..viz.html import write_viewer
    from .render import load_init, load_motions

    out = check_outputs(args, [("-o", args.out)])[0]
    for flag, text in (("--title", args.title), ("--init-label", args.init_label)):
        try:
            (text or "").encode("utf-8")
        except UnicodeEncodeError as e:  # a byte that is not UTF-8 (the shell passed it through as a surrogate)
            raise InputError(
                f"{flag}: not valid UTF-8 text (byte 0x{ord(text[e.start]) & 0xFF:02x} at character "
                f"{e.start}); give the text in UTF-8"
            ) from None
    if args.joint not in SMPL_JOINT_NAMES:
        raise InputError(f"--joint {args.joint!r}: unknown joint; expected one of {', '.join(SMPL_JOINT_NAMES)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        refined = load_motions(args.refined, "refined", "HTD-Refine")
        init = load_init(args, people=len(refined))
        gt = load_motions(args.gt, "gt", "ground truth") if args.gt else []
    refined = align_frames(refined, init)
    check_timeline_of(args, gt, init, refined)
    # a file name that is not UTF-8 still titles the page (its odd bytes shown as U+FFFD)
    title = args.title or Path(args.refined).name.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    from ..viz.html import MAX_VIEW_FRAMES, page_motions

    page = {"max_frames": args.max_frames or MAX_VIEW_FRAMES, "frame_range": _range(getattr(args, "range", None))}
    try:
        stride = page_motions(gt + init + refined, **page)[1]
    except ValueError as e:
        raise InputError(f"{args.refined}: {e}") from None
    write_viewer(out, gt + init + refined, title=title, joint=args.joint, body=args.body, **page)
    note = f"; 1 frame in {stride} shown (--range A:B pages at the full rate)" if stride > 1 else ""
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB{note}; open it in a browser, works offline)")
    return 0
