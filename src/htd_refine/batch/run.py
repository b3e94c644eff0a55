"""The batch driver: plan, skip what is done, run the rest (local pool or Ray), report.

Resume: an input whose output exists and validates (:func:`~htd_refine.batch.item.output_is_valid`)
is skipped (row status ``skipped``, its earlier figures kept) unless ``force``; the check reads
one small array per output and imports no torch. A failing input is a row with status
``error`` and does not stop the others.

Checked before anything is written (one line, exit code 2): ``-o`` must be a folder or a new path
(not a file, not a dangling symbolic link); no output may replace a file the batch reads; the
manifest must not be an input, an output or a special file, and an existing one must be JSON
Lines (it is appended to, never truncated: :mod:`.manifest`).

Ctrl-C, SIGTERM, SIGHUP (:func:`signals_interrupt`): the workers are stopped, their temporary
files removed (outputs are atomic, so none is half-written), every finished row is already in
the manifest, and :class:`_Interrupted` is raised for the command line to exit 128 + the signal
(130 for Ctrl-C); a rerun continues where it stopped. SIGKILL: the workers die with the driver
(:mod:`.local`), and a rerun removes what they left (the PID rule of :mod:`htd_refine.io.atomic`).
"""
from __future__ import annotations

import contextlib
import os
import signal
import stat
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from ..core.errors import OutputError
from ..io.atomic import check_output_path, remove_stale_temporaries_in
from ..pipeline.options import RefineOptions
from .inputs import expand, plan_items
from .item import output_is_valid
from .manifest import Manifest, looks_like_manifest, read_manifest

#: Seconds between progress lines when stderr is not a terminal.
PROGRESS_EVERY_S = 10.0


@dataclass
class BatchResult:
    rows: list  # manifest rows in input order
    manifest: str
    seconds: float
    interrupted: bool = False
    counts: dict = field(default_factory=dict)
    signum: Optional[int] = None  # the signal that interrupted the run

    @property
    def ok(self) -> bool:
        return not self.interrupted and self.counts.get("error", 0) == 0


class _Progress:
    """tqdm on a terminal; otherwise a short line every :data:`PROGRESS_EVERY_S` seconds."""

    def __init__(self, total: int, enabled: bool, stream=None, t0: Optional[float] = None):
        self.total, self.done, self.counts = total, 0, {}
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter() if t0 is None else t0  # the run's start: the summary's clock too
        self.last = time.monotonic()
        self.bar = None
        self.enabled = enabled and total > 0
        if self.enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc="batch", unit="item", file=self.stream, dynamic_ncols=True)

    def update(self, row: dict) -> None:
        self.done += 1
        self.counts[row["status"]] = self.counts.get(row["status"], 0) + 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix(self.counts, refresh=False)
            self.bar.update(1)
            return
        now = time.monotonic()
        if now - self.last >= PROGRESS_EVERY_S or self.done == self.total:
            self.last = now
            stats = ", ".join(f"{v} {k}" for k, v in sorted(self.counts.items()))
            # the rate only while running; the summary table gives the final one (the same definition)
            rate = ("" if self.done == self.total else
                    f", {refine_rate(self.counts.get('ok', 0), time.perf_counter() - self.t0):.1f} items/min refined")
            print(f"batch: {self.done}/{self.total} items ({stats}){rate}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def refine_rate(ok: int, seconds: float) -> float:
    """Items refined (status ok) per minute of the run's wall time: the one rate batch prints."""
    return ok / seconds * 60 if seconds > 0 and ok else 0.0


def check_out_dir(out_dir: Path) -> None:
    """``-o``: a folder or a path to create; :class:`OutputError` for a file, a dangling link or a path under a file."""
    if os.path.islink(out_dir) and not out_dir.exists():
        raise OutputError(f"-o {out_dir}: is a symbolic link to {os.readlink(out_dir)}, which does not exist; "
                          "give an output folder")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"-o {out_dir}: is a file, not a folder; give an output folder")
    anc = out_dir
    while not os.path.lexists(anc) and anc.parent != anc:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"-o {out_dir}: {anc} is a file, not a folder")


def check_manifest(man_path: Path, items, ex, flag: str = "--manifest") -> None:
    """``--manifest``: never an input (or a file the batch reads), an output, a folder or a special file."""
    who = f"--manifest {man_path}" if flag == "--manifest" else f"-o {man_path.parent}: the manifest {man_path}"
    outs = {os.path.normcase(it.output) for it in items}
    if os.path.normcase(str(man_path)) in outs:
        raise OutputError(f"{who}: is also the output of an input of this batch; give another file")
    try:
        st = man_path.stat()
    except OSError:
        st = None
    if st is None or stat.S_ISDIR(st.st_mode):
        check_output_path(man_path, flag=flag)  # a folder, a path under a file, an unwritable folder
        return
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{who}: not a regular file (a device, FIFO or socket); give a file")
    hit = ex.identities().get((st.st_dev, st.st_ino))
    if hit is not None:
        raise OutputError(f"{who}: is a file this batch reads ({hit}) and would be written to; "
                          "give another file")
    if not looks_like_manifest(man_path):
        raise OutputError(f"{who}: exists and is not a JSON Lines manifest (rows are appended "
                          "to it); give another file")
    check_output_path(man_path, flag=flag)  # its folder must be writable


@contextlib.contextmanager
def signals_interrupt(signums=(signal.SIGTERM, signal.SIGHUP, signal.SIGINT)):
    """In the main thread: the first of these signals raises :class:`BatchSignal` (a KeyboardInterrupt);
    later ones are ignored, so the clean-up they started is not cut short. Old handlers are restored."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def handler(signum, frame):
        if fired:
            return
        fired.append(signum)
        raise BatchSignal(signum)

    old = {}
    for sg in signums:
        with contextlib.suppress(ValueError, OSError, AttributeError):
            if signal.getsignal(sg) is signal.SIG_IGN:  # nohup, a background job: ignored stays ignored
                continue
            old[sg] = signal.signal(sg, handler)
    try:
        yield
    finally:
        for sg, h in old.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(sg, h)


class BatchSignal(KeyboardInterrupt):
    """A signal that stops the batch like Ctrl-C does; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def run_batch(specs, out_dir, options: "RefineOptions | dict | None" = None, *, workers: int = 1,
              ray_address: Optional[str] = None,
              cpus_per_task: float = 1.0, gpus_per_task: float = 0.0, retries: int = 2, force: bool = False,
              manifest: Optional[str] = None, progress: bool = True, glob: bool = True,
              on_note: Optional[Callable[[str], None]] = None) -> BatchResult:
    """Refine every input of ``specs`` into ``out_dir`` (see the package and module docstrings).

    options: a :class:`~htd_refine.pipeline.RefineOptions` for every item, or ``refine``'s parsed options as a
    dict (``vars(args)`` minus input/out/report; :func:`htd_refine.pipeline.options_from_cli` reads it).
    ray_address: None = the local process pool; "local" = a local Ray instance; else a cluster address.
    glob: expand patterns (a spec that names an existing path is always that path); False: every spec is literal.
    on_note: called with each of the driver's notes (duplicate inputs, skipped manifest lines), one line each.
    """
    t0 = time.perf_counter()
    out_dir = Path(out_dir).expanduser().absolute()
    check_out_dir(out_dir)
    ex = expand(specs, glob=glob)
    items = plan_items(specs, out_dir, expanded=ex)
    man_path = Path(manifest).expanduser().absolute() if manifest else out_dir / "manifest.jsonl"
    check_manifest(man_path, items, ex, "--manifest" if manifest else "-o")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"-o {out_dir}: cannot create the folder ({e.strerror or e.__class__.__name__})") from None
    stats: dict = {}
    old = {r["input"]: r for r in read_manifest(man_path, stats)}
    notes = list(ex.notes)
    if stats.get("skipped_lines"):
        notes.append(f"{man_path}: {stats['skipped_lines']} line(s) are not manifest rows; skipped (kept in the file)")
    for line in notes if on_note else ():
        on_note(line)
    man = Manifest(man_path, [it.input for it in items], previous=old)
    prog = _Progress(len(items), progress, t0=t0)
    counts: dict = {}

    def record(row: dict, write: bool = True) -> None:
        man.set(row, write)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        prog.update(row)

    if ray_address is None:  # temporaries of killed local writers (PID rule); on Ray, each task's own write does it
        remove_stale_temporaries_in(out_dir, [Path(it.output).name for it in items])
    todo = []
    interrupted = None
    try:
        for it in items:
            if not force and output_is_valid(it.output):
                prev = old.get(it.input, {})
                row = {**prev, "input": it.input, "output": it.output, "status": "skipped",
                       "seconds": prev.get("seconds"), "error": None}
                record(row)
            else:
                todo.append({"input": it.input, "output": it.output,
                             "options": options if isinstance(options, RefineOptions) else dict(options or {})})
        if todo:
            if ray_address is not None:
                from .ray_backend import run_ray

                run_ray(todo, record, address=ray_address, num_cpus=cpus_per_task, num_gpus=gpus_per_task,
                        retries=retries, local_cpus=max(1, workers) if workers > 1 else None)
            else:
                from .local import run_local

                run_local(todo, max(1, min(workers, len(todo))), retries, record)
    except KeyboardInterrupt as e:
        interrupted = getattr(e, "signum", signal.SIGINT)
    finally:
        man.close()
        prog.close()
    rows = [man.rows[i] for i in man.order if i in man.rows]
    res = BatchResult(rows=rows, manifest=str(man_path), seconds=time.perf_counter() - t0,
                      interrupted=interrupted is not None, counts=dict(counts), signum=interrupted)
    if interrupted is not None:
        raise _Interrupted(res)
    return res


class _Interrupted(KeyboardInterrupt):
    """KeyboardInterrupt carrying the partial :class:`BatchResult` (manifest already written)."""

    def __init__(self, result: BatchResult):
        super().__init__("interrupted")
        self.result = result


def summary_table(res: BatchResult, total_items: Optional[int] = None) -> str:
    """The end-of-batch table: counts by status, time, throughput, and the failed inputs."""
    n = total_items if total_items is not None else len(res.rows)
    done = [r for r in res.rows if r["status"] == "ok"]
    lines = ["status    items", "--------  -----"]
    for st in ("ok", "skipped", "error"):
        lines.append(f"{st:<8}  {res.counts.get(st, 0):>5}")
    if res.interrupted:
        lines.append(f"{'not run':<8}  {n - len(res.rows):>5}  (interrupted)")
    rate = refine_rate(len(done), res.seconds)
    frames = sum(int(r.get("frames") or 0) for r in done)
    lines.append(f"wall {res.seconds:.1f} s, {rate:.1f} items/min refined, {frames} frames; manifest {res.manifest}")
    bad = [r for r in res.rows if r["status"] == "error"]
    if bad:
        lines.append("failed:")
        # the error names its file already where it comes from refine ("FILE: field ...")
        lines += [f"  {r.get('error')}" if str(r.get("error") or "").startswith(r["input"])
                  else f"  {r['input']}: {r.get('error')}" for r in bad[:20]]
        if len(bad) > 20:
            lines.append(f"  ... and {len(bad) - 20} more (see the manifest)")
    return "\n".join(lines)
