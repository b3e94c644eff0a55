"""``htd-refine inspect FILE``: what a file holds and which conventions it follows."""
from __future__ import annotations

from .refine import add_input_arguments, read_any


def add_arguments(p) -> None:
    add_input_arguments(p)


def run(args) -> int:
    from ..io.inspect import describe

    print(describe(read_any(args), track=args.track))
    return 0
