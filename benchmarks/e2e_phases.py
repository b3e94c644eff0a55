"""Where the wall of one `htd-refine refine` process goes, phase by phase, main thread and second thread (issue 22).

    PYTHONPATH=src python benchmarks/e2e_phases.py [--src OLD/src src] [--frames 1000] [--repeats 3]
        [--threads auto] [--env NAME=VALUE ...]

Each repeat runs the 1,000-frame walk of ``benchmarks/long_refine.py`` through the real command line as the program
(``cli.main()`` with ``sys.argv``: the collector frozen after torch's import, the fast exit), under
``/usr/bin/time``, in a probe process that wraps the CLI's phases and ``refine_stages.STAGES`` with timers: for
each phase its wall time, the **main thread's** CPU (``time.thread_time``) and the process's (the difference is
the second thread's: the solver's halves with ``--threads auto`` on a free core, or a BLAS thread). The phases in
the order they run: the interpreter's start (process start time from ``/proc``, 10 ms resolution, to the probe's
first line), the CLI's own imports and parser, ``import torch``, parsing, the command (``refine_file``'s stages
inside it), what follows the command's return up to the last ``atexit`` handler, and the rest (``os._exit``:
the outer ``/usr/bin/time`` wall less the probe's). ``--env A=B`` runs each repeat a second time with those
variables set (alternately), e.g. ``--env OPENBLAS_NUM_THREADS=1``; ``--src``: each source tree in turn (a stage
an older tree lacks is not timed); the benchmark's base environment is
``long_refine.timed``'s (``OMP_NUM_THREADS=1``). The timers themselves cost ≈ 1 µs a call (a few thousand
calls). Prints every repeat's phases and the medians; nothing is asserted (figures of a shared machine).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if sys.argv[1:2] != ["--probe"]:  # the probe imports the tree its PYTHONPATH names (--src)
    sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

def _since_start() -> float:
    """Seconds since this process started (``/proc/self/stat`` field 22, clock ticks since boot)."""
    with open("/proc/self/stat") as f:
        start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
    return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")


def _probe(out_json: str, cli_argv: list) -> None:
    """Run ``htd-refine *cli_argv`` as the program with timers; the figures go to ``out_json`` at exit."""
    import atexit
    import collections
    import functools

    startup = _since_start()
    w0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
    acc = collections.defaultdict(float)
    order: list = []

    def wrap(owner, name, label):
        f = getattr(owner, name)

        @functools.wraps(f)
        def timed(*a, **k):
            import threading

            main = threading.current_thread() is threading.main_thread()
            if label not in order:
                order.append(label)
            w, c, p = time.perf_counter(), time.thread_time(), time.process_time()
            try:
                return f(*a, **k)
            finally:
                acc[label, "wall"] += time.perf_counter() - w if main else 0.0
                acc[label, "main" if main else "second"] += time.thread_time() - c
                acc[label, "process"] += time.process_time() - p if main else 0.0
                acc[label, "calls"] += 1

        setattr(owner, name, timed)
        return f

    import importlib

    import htd_refine.cli as cli

    wrap(cli, "build_parser", "CLI imports + parser (build_parser)")
    orig_import = cli._import_torch

    def import_torch(program):
        w, c, p = time.perf_counter(), time.thread_time(), time.process_time()
        orig_import(program)
        order.append("import torch")
        acc["import torch", "wall"] = time.perf_counter() - w
        acc["import torch", "main"] = time.thread_time() - c
        acc["import torch", "process"] = time.process_time() - p
        acc["import torch", "calls"] = 1
        from refine_stages import STAGES

        import htd_refine.commands.refine as cmd

        wrap(cmd, "run", "the command (commands.refine.run)")
        for module, qual, label in STAGES:
            owner = importlib.import_module(module)
            *path, name = qual.split(".")
            for q in path:
                owner = getattr(owner, q)
            if getattr(owner, name, None) is None:  # an older tree
                continue
            f = wrap(owner, name, label.strip())
            for m in list(sys.modules.values()):  # modules that imported the function by name
                if getattr(m, "__name__", "").startswith("htd_refine") and m is not owner and \
                        getattr(m, name, None) is f:
                    setattr(m, name, getattr(owner, name))

    cli._import_torch = import_torch
    marks: dict = {}
    from htd_refine.core import fast_exit

    orig_run_exit = fast_exit.exit_now

    def exit_now(code):
        marks["returned"] = (time.perf_counter(), time.thread_time(), time.process_time())
        orig_run_exit(code)

    fast_exit.exit_now = exit_now

    def dump():
        w, c, p = time.perf_counter(), time.thread_time(), time.process_time()
        rows = {"interpreter start": {"wall": startup}}
        rows["probe total"] = {"wall": w - w0, "main": c - c0, "process": p - p0}
        if "returned" in marks:
            rw, rc, rp = marks["returned"]
            rows["after the command (flush, atexit)"] = {"wall": w - rw, "main": c - rc, "process": p - rp}
        for label in order:
            rows[label] = {k: acc[label, k] for k in ("wall", "main", "second", "process", "calls")}
        Path(out_json).write_text(json.dumps({"order": list(rows), "rows": rows}))

    atexit.register(dump)
    sys.argv = ["htd-refine", *cli_argv]
    cli.main()


def _run_once(src: Path, out: Path, threads: str, env_extra: dict, tmp: Path, tree: Path) -> dict:
    from long_refine import refine_cmd, timed

    probe_json = tmp / "probe.json"
    probe_json.unlink(missing_ok=True)
    cmd = refine_cmd(src, out, "auto", threads)
    cmd = [cmd[0], str(Path(__file__).resolve()), "--probe", str(probe_json), "--", *cmd[3:]]
    r = timed(cmd, {"PYTHONPATH": str(tree), **env_extra})
    rows = json.loads(probe_json.read_text())
    rows["outer"] = {"wall": r["wall_s"], "process": r["cpu_s"], "rss": r["peak_rss_mb"], "load": r["load_before"],
                     "sys": r["sys_s"], "faults": r["minor_faults"]}
    return rows


def _print(name: str, runs: list) -> None:
    print(f"{name}: {len(runs)} runs; outer wall {', '.join(str(r['outer']['wall']) for r in runs)} s, CPU "
          f"{', '.join(str(r['outer']['process']) for r in runs)} s (system "
          f"{', '.join(str(r['outer']['sys']) for r in runs)} s), minor faults "
          f"{', '.join(str(r['outer']['faults']) for r in runs)}, load {runs[0]['outer']['load']}")
    print(f"  {'phase (medians)':52s} {'wall':>7s} {'main CPU':>9s} {'others':>7s} {'proc CPU':>9s}  calls")
    for label in runs[0]["order"]:
        def med(k):
            v = [r["rows"].get(label, {}).get(k) for r in runs]
            v = [x for x in v if x is not None]
            return f"{statistics.median(v):.3f}" if v else "-"
        others = [r["rows"].get(label, {}) for r in runs]
        others = [x["process"] - x["main"] for x in others if x.get("main") is not None and x.get("process")]
        others = f"{statistics.median(others):.3f}" if others else "-"
        print(f"  {label:52s} {med('wall'):>7s} {med('main'):>9s} {others:>7s} {med('process'):>9s}  "
              f"{med('calls').split('.')[0]}")
    rest = [r["outer"]["wall"] - r["rows"]["probe total"]["wall"] - r["rows"]["interpreter start"]["wall"]
            for r in runs]
    print(f"  {'os._exit and /usr/bin/time (outer wall - probe - start)':52s} {statistics.median(rest):7.3f}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--probe"]:
        _probe(argv[1], argv[3:])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, nargs="+", default=[ROOT / "src"], help="source trees (holding htd_refine/)")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="auto")
    ap.add_argument("--env", nargs="*", default=[], help="NAME=VALUE: a second variant with these set")
    a = ap.parse_args(argv)
    from long_refine import _machine, write_inputs

    envs = {"": {}}
    if a.env:
        envs[" " + " ".join(a.env)] = dict(kv.split("=", 1) for kv in a.env)
    variants = {f"{t.resolve()}{k}": (t.resolve(), e) for t in a.src for k, e in envs.items()}
    print(f"machine: {_machine()}; load {os.getloadavg()[0]:.1f}; {a.frames:,} frames, --threads {a.threads}")
    runs: dict = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src, _ = write_inputs(a.frames, tmp / "in")
        for rep in range(a.repeats):
            for k in (list(variants) if rep % 2 == 0 else list(variants)[::-1]):
                tree, env = variants[k]
                runs[k].append(_run_once(src, tmp / "out.npz", a.threads, env, tmp, tree))
                o = runs[k][-1]["outer"]
                print(f"{rep + 1}. {k}: {o['wall']} s wall, {o['process']} s CPU (system {o['sys']} s, "
                      f"{o['faults']} minor faults), {o['rss']} MB, load {o['load']}", flush=True)
    for k, rs in runs.items():
        _print(k, rs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
