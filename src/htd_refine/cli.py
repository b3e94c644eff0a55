"""``htd-refine``: the command line.

Each command lives in ``htd_refine.commands.<module>`` with ``add_arguments(parser)`` and
``run(args) -> int``. Command modules keep heavy imports (torch) inside ``run`` so that
``htd-refine --help`` answers at once. ``refine`` (and ``batch``, per input) is parse -> a typed
:class:`~htd_refine.pipeline.RefineJob` -> :func:`~htd_refine.pipeline.refine_file` -> print.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback

from . import __version__

#: (command, module, one-line help), in the order of the pipeline.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("demo", "demo", "run the whole method on a built-in example (no licensed files needed)"),
    ("refine", "refine", "refine an HMR result (GVHMR, TRAM, WHAM, Human3R or npz) with HTD-Refine"),
    ("batch", "batch", "refine many inputs into one folder (local process pool or Ray), resumable, with a manifest"),
    ("keypoints", "keypoints", "detect COCO-17 2D keypoints in a video (per person, cached beside the video)"),
    ("render", "render", "render the refined motion over the input video and in a world view (MP4)"),
    ("view", "view", "write a self-contained HTML 3D viewer of the motion(s), opens offline"),
    ("inspect", "inspect", "print what a file holds: frames, fps, people, fields and conventions"),
    ("export", "export", "write a motion as GLB, FBX, a Blender scene (skinned body, animation, camera), BVH, "
                         "AMASS-style npz, or GVHMR- or WHAM-style results"),
    ("eval", "eval", "compute Jitter, FS, MPJVE, MPJAE, WA/W-MPJPE, RTE, PA-MPJPE against ground truth"),
    ("bench", "bench", "benchmark init, filters and HTD-Refine on motion capture with simulated HMR errors"),
    ("train-pva", "train_pva", "train PVA-Net (keypoint encoder) on motion capture"),
    ("predict-pva", "predict_pva", "predict 2D keypoints, velocities and accelerations with PVA-Net"),
    ("eval-pva", "eval_pva", "evaluate PVA-Net cues (PCE, PCK, 2D ACCEL) on validation clips"),
)


class _Unavailable:
    """Stand-in for a command whose module failed to import, so ``--help`` still works."""

    def __init__(self, name: str, err: Exception):
        self.name, self.err = name, err

    def add_arguments(self, parser):
        parser.add_argument("rest", nargs=argparse.REMAINDER)

    def run(self, args) -> int:
        print(f"htd-refine {self.name}: not available in this install ({self.err})", file=sys.stderr)
        return 2


def _load(module: str, name: str):
    try:
        return importlib.import_module(f"htd_refine.commands.{module}")
    except ImportError as e:
        return _Unavailable(name, e)


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = argparse.ArgumentParser(
        prog="htd-refine",
        description="HTD-Refine: make monocular human motion recovery look and measure like real motion.",
    )
    parser.add_argument("--version", action="version", version=f"htd-refine {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error (otherwise: one line, exit code 2 for bad input)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    handlers = {}
    for name, module, help_ in COMMANDS:
        mod = _load(module, name)
        p = sub.add_parser(name, help=help_, description=help_)
        mod.add_arguments(p)
        handlers[name] = mod
    return parser, handlers


#: commands whose work needs torch (export, inspect, view... stay torch-free where they can: issue 20)
TORCH_COMMANDS = frozenset({"demo", "refine", "batch", "bench", "train-pva", "predict-pva", "eval-pva"})


def _passive_openmp() -> None:
    """Idle OpenMP threads sleep instead of spinning (``OMP_WAIT_POLICY=PASSIVE``, unless the caller set it).

    Read once, when torch loads its OpenMP runtime. With ``--threads 2`` on a shared 2-core machine the spinning
    thread doubled the CPU of a 1,000-frame refine and slowed it (17.5–19.7 s of CPU, 37–50 s wall vs 8.4–10.9 s,
    17–23 s passive; the same output; docs/long.md). One thread (the default) has nothing to spin."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _import_torch_holding_ctrl_c() -> None:
    """Import torch with SIGINT held until the import is done, then raise KeyboardInterrupt if one came.

    A KeyboardInterrupt raised inside torch's C++ start-up is not catchable: pybind11 calls terminate and the
    process aborts (exit -6, no message) instead of reaching :func:`main`'s handler (exit 130).
    """
    import signal
    import threading

    if "torch" in sys.modules or threading.current_thread() is not threading.main_thread():
        import torch  # noqa: F401
        return
    got: list = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        import torch  # noqa: F401
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt


def _import_torch(program: bool) -> None:
    """:func:`_import_torch_holding_ctrl_c`; as the program, without the garbage collector's passes over torch's
    objects (:mod:`htd_refine.core.startup_gc`: ≈ 0.2 s of CPU during the import, 0.1 s later)."""
    if not program:
        _import_torch_holding_ctrl_c()
        return
    from .core.startup_gc import imports_without_gc

    with imports_without_gc():
        _import_torch_holding_ctrl_c()


#: flags that take an optional ``on``/``off`` (``nargs="?"``, ``const="on"``)
ON_OFF_FLAGS = ("--contact-energy",)


def bare_on_off_flags(argv: list) -> list:
    """``argv`` with each bare on/off flag (:data:`ON_OFF_FLAGS`) not followed by one of its values
    (:data:`~htd_refine.pipeline.options.CONTACT_MODES`: ``on``, ``off``, ``velocity``) written ``FLAG=on``: argparse
    gives an optional value the next word whatever it is, so ``refine --contact-energy INPUT`` would read the input
    path as the flag's value ("invalid choice") and lose the positional."""
    out = list(argv)
    if not any(w in ON_OFF_FLAGS for w in out):  # the values' module only where such a flag is given
        return out
    from .pipeline.options import CONTACT_MODES

    for i, w in enumerate(out):
        if w in ON_OFF_FLAGS and (i + 1 == len(out) or out[i + 1].lower() not in CONTACT_MODES):
            out[i] = f"{w}=on"
        elif w == "--":  # what follows is positional
            break
    return out


def main(argv=None) -> int:
    """:func:`_main`; run as the program (``argv`` None: ``htd-refine``, ``python -m htd_refine``), a command that
    loaded torch then ends without the interpreter's teardown (≈ 0.4 s of CPU; :mod:`htd_refine.core.fast_exit`)."""
    rc = _main(argv)
    if argv is None and "torch" in sys.modules:
        from .core.fast_exit import exit_now

        exit_now(rc)
    return rc


def _main(argv=None) -> int:
    """Run one command; exit codes: 0 done, 2 bad input/option/output path (one line naming the file and the
    field), 1 an unexpected internal error (one line; ``--debug`` shows the traceback), 130 interrupted."""
    try:  # a Ctrl-C while the parser builds or the options parse meets the same handler as one in run()
        from .core.errors import InputError

        parser, handlers = build_parser()
        given = sys.argv[1:] if argv is None else list(map(str, argv))
        words = [w for w in given if not w.startswith("-")]
        # parsing itself imports torch (option types, defaults)
        if words and words[0] in TORCH_COMMANDS and not {"-h", "--help"} & set(given):
            _passive_openmp()
            from .core.malloc import keep_freed_memory

            keep_freed_memory()  # freed arrays reused, not unmapped and faulted in again (core/malloc.py)
            _import_torch(program=argv is None)
        args = parser.parse_args(bare_on_off_flags(given))
    except KeyboardInterrupt:
        return _interrupted()
    if not args.command:
        parser.print_help()
        return 0
    debug = bool(getattr(args, "debug", False))
    try:
        return int(handlers[args.command].run(args) or 0)
    except (InputError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as e:
        # bad input, an unusable output path, missing weights or a wrong path
        if debug:
            traceback.print_exc()
        print(f"htd-refine {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as e:  # a bug: say so in one line; --debug shows where
        if debug:
            traceback.print_exc()
        print(f"htd-refine {args.command}: internal error ({e.__class__.__name__}: {_one_line(e)})"
              + ("" if debug else "; rerun with --debug for the traceback"), file=sys.stderr)
        return 1


def _interrupted() -> int:
    """Exit code 130 for a Ctrl-C, with one line.

    A Ctrl-C that lands while C code runs Python source (``PyRun_String``, as torch's import does) sets
    CPython's "unhandled KeyboardInterrupt" flag even though we handle it here, and the interpreter then
    kills itself with SIGINT at exit (code -2, not 130). Running an empty string the same way resets it."""
    print("interrupted", file=sys.stderr)
    try:
        import ctypes

        ctypes.pythonapi.PyRun_SimpleString(b"")
    except Exception:  # not CPython: nothing to reset
        pass
    return 130


def _one_line(e: BaseException) -> str:
    msg = str(e) if str(e) else e.__class__.__name__
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        msg = f"{e.filename}: {e.strerror}"
    return " ".join(msg.split())[:500]


if __name__ == "__main__":
    sys.exit(main())
