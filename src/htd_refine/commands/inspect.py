"""``htd-refine inspect FILE``: what a file holds and which conventions it follows."""
from __future__ import annotations

from .refine import add_input_arguments, read_any


def add_arguments(p) -> None:
    add_input_arguments(p)


def run(args) -> int:
    from ..io.inspect import describe
    from ..optim.camera import camera_smoothing_sigma

    def policy(seq) -> str:  # what refine's default camera policy would do (the optimizer's rule, not io's)
        sig = camera_smoothing_sigma("auto", seq)
        return "refine --camera-smoothing auto: " + (
            f"Gaussian low-pass, sigma {sig:g} frames" if sig > 0 else "left untouched"
        )

    print(describe(read_any(args), track=args.track, camera_policy=policy))
    return 0
