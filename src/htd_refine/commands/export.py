"""``htd-refine export IN --to glb|fbx|blend|bvh|amass|gvhmr|wham|npz -o OUT``."""
from __future__ import annotations

from .refine import add_body_arguments, add_input_arguments, read_any


def add_arguments(p) -> None:
    add_input_arguments(p)
    add_body_arguments(p)  # glb/fbx/blend: whose surface (the open body's, or your SMPL-family model's)
    p.add_argument(
        "--to",
        default="auto",
        choices=("auto", "glb", "fbx", "blend", "bvh", "amass", "gvhmr", "wham", "npz"),
        help="output format (default: from the output's suffix)",
    )
    p.add_argument("-o", "--out", required=True, help="output file")
    p.add_argument(
        "--template",
        metavar="PATH",
        help="original hmr4d_results.pt / wham_output.pkl whose other keys are kept (gvhmr, wham)",
    )
    p.add_argument(
        "--units", default="cm", choices=("cm", "m"), help="BVH length unit (default cm, as Blender expects)"
    )
    p.add_argument(
        "--rig",
        default="smpl",
        choices=("smpl", "mixamo"),
        help="bone names of glb/fbx/blend: SMPL's, or Mixamo's (Unity humanoid, Unreal, Mixamo retargeters)",
    )
    p.add_argument(
        "--video",
        metavar="VIDEO",
        help="blend: the input video, shown behind the camera view (default: "
        "GVHMR's 0_input_video.mp4 beside the input, if there)",
    )
    p.add_argument(
        "--blender",
        metavar="EXE",
        help="fbx/blend: run this Blender executable instead of the bpy module "
        "(default: bpy if installed, pip install -e '.[blender]', else `blender` on PATH)",
    )
    p.add_argument("--force", action="store_true", help="allow -o to replace the input or the --template file")


def _people(args):
    """Every person to export when the input holds several (a ``refine --track all`` output, or ``--track all``),
    else None."""
    from pathlib import Path

    from ..io.people import is_people_file, load_people

    is_npz = Path(args.input).suffix.lower() == ".npz"
    if getattr(args, "track", None) != "all" and not (is_npz and is_people_file(args.input)):
        return None
    if is_npz:
        people = load_people(args.input)
    else:
        from ..io.readers import read_all_tracks

        people = read_all_tracks(args.input, format=args.format, fps=args.fps, long_gaps=args.long_gaps)
    if getattr(args, "track", None) not in (None, "all"):
        people = [p for p in people if p.meta.get("track") == args.track]
        if not people:
            from ..core.errors import InputError

            raise InputError(f"{args.input}: no person with track {args.track}")
    return people


def _scene_body(args):
    """None (the open body of each person's family) or the user's SMPL-family body, checked before any reading."""
    if getattr(args, "body", "skeleton") == "skeleton":
        return None
    from ..body import make_body
    from ..core.errors import InputError

    if not args.body_model:
        raise InputError(f"--body {args.body} needs --body-model PATH (SMPL files are licence-gated and not shipped)")
    try:
        kw = {"coco_regressor": args.coco_regressor} if args.coco_regressor else {}
        return make_body(args.body, family=args.body, model_path=args.body_model, **kw)
    except (ValueError, OSError) as e:
        raise InputError(f"--body-model {args.body_model}: {e}") from None


def run(args) -> int:
    from pathlib import Path

    from ..io.atomic import check_outputs
    from ..io.writers import MULTI_PERSON_FORMATS, output_format, write_output, write_scene

    # before any reading: -o must be writable and must not be the input or the template (the original,
    # with its net_outputs, would be lost) unless --force
    check_outputs(args, [("-o", args.out)])
    to = output_format(args.out, args.to)
    if to in MULTI_PERSON_FORMATS:  # one scene with every person; checks that need no reading first
        from ..io.writers.blender import check_scene_export

        video = check_scene_export(to, args)
        body = _scene_body(args)
        people = _people(args) or [read_any(args)]
        out = write_scene(args.out, people, to, body=body, rig=args.rig, video=video, blender=args.blender)
        print(
            f"wrote {out} ({len(people)} {'person' if len(people) == 1 else 'people'}, "
            f"{max(p.num_frames for p in people)} frames at {people[0].fps:g} fps)"
        )
        return 0
    people = _people(args)
    if people is not None and len(people) > 1:  # several people: one file each, OUT_track<id>.<ext>
        o = Path(args.out)
        dests = [o.with_name(f"{o.stem}_track{p.meta.get('track')}{o.suffix}") for p in people]
        check_outputs(args, [("-o", d) for d in dests])
        for p, d in zip(people, dests):
            out = write_output(d, p, to=args.to, template=args.template, units=args.units)
            print(f"wrote {out} (track {p.meta.get('track')}, {p.num_frames} frames at {p.fps:g} fps)")
        return 0
    seq = people[0] if people else read_any(args)
    out = write_output(args.out, seq, to=args.to, template=args.template, units=args.units)
    print(f"wrote {out} ({seq.num_frames} frames at {seq.fps:g} fps)")
    return 0
