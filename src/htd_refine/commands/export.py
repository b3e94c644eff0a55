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


def run(args) -> int:
    from ..io.atomic import check_output_path, input_files
    from ..io.writers import write_output

    # before any reading: -o must be writable and must not be the input or the template (the original,
    # with its net_outputs, would be lost) unless --force
    check_output_path(args.out, flag="-o", inputs=input_files(args.input) + ([args.template] if args.template else []),
                      force=args.force)
    seq = read_any(args)
    out = write_output(args.out, seq, to=args.to, template=args.template, units=args.units)
    print(f"wrote {out} ({seq.num_frames} frames at {seq.fps:g} fps)")
    return 0
