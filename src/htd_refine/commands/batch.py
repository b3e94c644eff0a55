"""``htd-refine batch INPUTS... -o OUT_DIR``: refine many inputs into one folder, resumably, with a manifest.

Every option of ``refine`` (``--iters``, ``--cues``, ``--solver``, ``--body``, ...) is accepted and
passed to each input: the options are taken from :mod:`htd_refine.commands.refine`'s own argument
builders, so the two commands never drift apart. See :mod:`htd_refine.batch`.
"""
from __future__ import annotations

import sys

#: refine's per-input arguments that batch replaces with its own.
_NOT_PASSED = ("input", "out", "report")


class _RefineOptions:
    """Argument-group proxy: lets ``refine.add_arguments`` add its options, minus the per-input ones."""

    def __init__(self, group):
        self._group = group
        self.dests: list[str] = []

    def add_argument(self, *names, **kw):
        if names and names[0] == "input":
            return None
        if any(n in ("-o", "--out", "--report") for n in names):
            return None
        action = self._group.add_argument(*names, **kw)
        self.dests.append(action.dest)
        return action

    def __getattr__(self, name):  # add_argument_group, add_mutually_exclusive_group, ...
        return getattr(self._group, name)


def add_arguments(p) -> None:
    from . import refine

    p.epilog = ("exit codes: 0 every input refined (or already done), 1 some input failed (its manifest row "
                "says why; the others are done), 2 a bad command line, output folder or manifest (nothing run), "
                "130 Ctrl-C, 143 SIGTERM (finished items are kept; rerun to continue)")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="inputs: paths (any format refine reads; a path that exists is always that path), "
                        "globs ('runs/*/hmr4d_results.pt', quoted; [*] [?] [[] match * ? [ literally) or @list.txt")
    p.add_argument("--no-glob", dest="glob", action="store_false",
                   help="take every INPUT and list line as a literal path, never as a pattern")
    p.add_argument("-o", "--out-dir", required=True, metavar="DIR",
                   help="output folder: one <name>.npz per input (named from the input) and manifest.jsonl")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (one torch thread each; default 1)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run on Ray: a local instance (--ray) or an existing cluster (--ray auto | HOST:PORT | ray://HOST:10001); "
        "inputs and DIR must be at the same paths on every node",
    )
    p.add_argument("--cpus-per-task", type=float, default=1.0, help="Ray: CPUs each task asks for (default 1)")
    p.add_argument(
        "--gpus-per-task",
        type=float,
        default=0.0,
        help="Ray: GPUs each task asks for (default 0; use with --device cuda)",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=2,
        help="re-runs of an item whose worker died (killed, out of memory); a bad input is not retried (default 2)",
    )
    p.add_argument("--force", action="store_true", help="refine again inputs whose output exists and validates")
    p.add_argument("--manifest", metavar="JSONL", help="manifest path (default DIR/manifest.jsonl)")
    g = _RefineOptions(p.add_argument_group("refine options (passed to every input)"))
    refine.add_arguments(g)
    p.set_defaults(_refine_dests=tuple(g.dests))


def run(args) -> int:
    from ..batch.run import BatchSignal, _Interrupted, run_batch, signals_interrupt, summary_table

    if args.ray is not None:
        from ..batch.ray_backend import INSTALL_HINT, ray_available

        if not ray_available():
            print(f"htd-refine batch: error: {INSTALL_HINT}", file=sys.stderr)
            return 2
    if args.workers < 1 or args.retries < 0:
        print("htd-refine batch: error: --workers must be >= 1 and --retries >= 0", file=sys.stderr)
        return 2
    from ..core.errors import InputError
    from ..pipeline.options import options_from_cli
    from ..pipeline.seams import check_given
    from ..pipeline.steps import check_options

    given = {d: getattr(args, d) for d in args._refine_dests}
    options = options_from_cli(given)  # typed, once for every item
    try:  # a bad combination of options is the command line's error (exit 2, nothing run), not every item's
        check_given(given)
        check_options(options)
    except InputError as e:
        print(f"htd-refine batch: error: {e}", file=sys.stderr)
        return 2
    try:
        with signals_interrupt():
            res = run_batch(
                args.inputs,
                args.out_dir,
                options,
                workers=args.workers,
                ray_address=args.ray,
                cpus_per_task=args.cpus_per_task,
                gpus_per_task=args.gpus_per_task,
                retries=args.retries,
                force=args.force,
                manifest=args.manifest,
                progress=not args.quiet,
                glob=getattr(args, "glob", True),
                on_note=_notes_printer(),
            )
    except _Interrupted as e:
        print(summary_table(e.result), file=sys.stderr)
        how = "interrupted" if e.result.signum in (None, 2) else f"stopped by {signal_name(e.result.signum)}"
        print(f"{how}: finished items are in the manifest; rerun the same command to continue", file=sys.stderr)
        return 128 + (e.result.signum or 2)
    except BatchSignal as e:  # while planning, before any item ran
        print(f"htd-refine batch: stopped by {signal_name(e.signum)} before any input was refined", file=sys.stderr)
        return 128 + e.signum
    print(summary_table(res))
    return 0 if res.counts.get("error", 0) == 0 else 1


def _notes_printer():
    """A driver-note sink: each note on stderr, at most 10, then one line saying there are more."""
    shown: list = []

    def note(line: str) -> None:
        shown.append(line)
        if len(shown) <= 10:
            print(f"htd-refine batch: note: {line}", file=sys.stderr)
        elif len(shown) == 11:
            print("htd-refine batch: note: more notes not shown", file=sys.stderr)

    return note


def signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"
