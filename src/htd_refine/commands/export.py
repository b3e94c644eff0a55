"""``htd-refine export IN --to bvh|amass|gvhmr|wham|npz -o OUT``."""
from __future__ import annotations

from .refine import add_input_arguments, read_any


def add_arguments(p) -> None:
    add_input_arguments(p)
    p.add_argument("--to", default="auto", choices=("auto", "bvh", "amass", "gvhmr", "wham", "npz"),
                   help="output format (default: from the output's suffix)")
    p.add_argument("-o", "--out", required=True, help="output file")
    p.add_argument("--template", metavar="PATH",
                   help="original hmr4d_results.pt / wham_output.pkl whose other keys are kept (gvhmr, wham)")
    p.add_argument("--units", default="cm", choices=("cm", "m"), help="BVH length unit (default cm, as Blender expects)")
    p.add_argument("--force", action="store_true", help="allow -o to replace the input or the --template file")


def _people(args):
    """Every person to export when the input holds several (a ``refine --track all`` output, or ``--track all``), else None."""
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
            from ..io.npz import InputError

            raise InputError(f"{args.input}: no person with track {args.track}")
    return people


def run(args) -> int:
    from pathlib import Path

    from ..io.atomic import check_outputs
    from ..io.writers import write_output

    # before any reading: -o must be writable and must not be the input or the template (the original,
    # with its net_outputs, would be lost) unless --force
    check_outputs(args, [("-o", args.out)])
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
