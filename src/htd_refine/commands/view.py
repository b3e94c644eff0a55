"""``htd-refine view REFINED.npz [--init INIT.npz | --input HMR_OUTPUT] [--gt GT.npz] -o view.html``."""
from __future__ import annotations

from pathlib import Path

from .render import add_motion_arguments


def add_arguments(p) -> None:
    add_motion_arguments(p)
    p.add_argument("-o", "--out", required=True, help="output HTML file (self-contained, opens offline)")
    p.add_argument("--joint", default="left_ankle", help="joint plotted first (default left_ankle; any SMPL joint can be picked in the page)")
    p.add_argument("--title", default=None, help="page title (default: the refined file's name)")
    p.add_argument("--init-label", default=None, help="legend text of the initialization")
    p.add_argument("--body", default="mesh", choices=("mesh", "capsules"),
                   help="draw the skinned body (default; a toggle in the page switches to capsules) or capsules only")


def run(args) -> int:
    import warnings

    from ..conventions import SMPL_JOINT_NAMES
    from ..io.npz import InputError
    from ..viz.html import write_viewer
    from .render import load_init, load_motions

    out = Path(args.out)
    inputs = [Path(p).resolve() for p in (args.refined, args.init, args.input, args.gt) if p]
    if out.resolve() in inputs:
        raise InputError(f"{out}: output would overwrite an input")
    if out.is_dir():
        raise InputError(f"{out}: output is a folder")
    if args.joint not in SMPL_JOINT_NAMES:
        raise InputError(f"--joint {args.joint!r}: unknown joint; expected one of {', '.join(SMPL_JOINT_NAMES)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        refined = load_motions(args.refined, "refined", "HTD-Refine")
        init = load_init(args, people=len(refined))
        gt = load_motions(args.gt, "gt", "ground truth") if args.gt else []
    refined = align_frames(refined, init)
    write_viewer(out, gt + init + refined, title=args.title or Path(args.refined).name, joint=args.joint,
                 body=args.body)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB; open it in a browser, works offline)")
    return 0


def align_frames(refined, init):
    """Give a single refined motion the video frame indices the HMR reader found (tracks that start late)."""
    import dataclasses

    if init and len(refined) == 1 and len(init[0].frames) == refined[0].num_frames:
        return [dataclasses.replace(refined[0], frames=init[0].frames)]
    return refined
