"""The batch driver: plan, skip what is done, run the rest (local pool or Ray), report.

Resume: an input whose output exists and validates (:func:`~htd_refine.batch.item.output_is_valid`)
is skipped (row status ``skipped``, its earlier figures kept) unless ``force``; the check reads
one small array per output and imports no torch. A failing input is a row with status
``error`` and does not stop the others.

Ctrl-C: the workers are stopped, their temporary files removed (outputs are atomic, so none is
half-written), the manifest is written with every finished row, and KeyboardInterrupt is
raised again for the command line to exit 130; a rerun continues where it stopped.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .inputs import plan_items
from .item import output_is_valid
from .local import _remove_temporaries
from .manifest import Manifest, read_manifest

#: Seconds between progress lines when stderr is not a terminal.
PROGRESS_EVERY_S = 10.0


@dataclass
class BatchResult:
    rows: list  # manifest rows in input order
    manifest: str
    seconds: float
    interrupted: bool = False
    counts: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.interrupted and self.counts.get("error", 0) == 0


class _Progress:
    """tqdm on a terminal; otherwise a short line every :data:`PROGRESS_EVERY_S` seconds."""

    def __init__(self, total: int, enabled: bool, stream=None):
        self.total, self.done, self.counts = total, 0, {}
        self.stream = stream or sys.stderr
        self.t0 = self.last = time.monotonic()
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
            rate = self.done / max(now - self.t0, 1e-9) * 60
            stats = ", ".join(f"{v} {k}" for k, v in sorted(self.counts.items()))
            print(f"batch: {self.done}/{self.total} items ({stats}), {rate:.1f} items/min", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_batch(specs, out_dir, options: Optional[dict] = None, *, workers: int = 1, ray_address: Optional[str] = None,
              cpus_per_task: float = 1.0, gpus_per_task: float = 0.0, retries: int = 2, force: bool = False,
              manifest: Optional[str] = None, progress: bool = True) -> BatchResult:
    """Refine every input of ``specs`` into ``out_dir`` (see the package and module docstrings).

    options: ``refine``'s parsed options (``vars(args)`` minus input/out/report), passed to each item.
    ray_address: None = the local process pool; "local" = a local Ray instance; else a cluster address.
    """
    t0 = time.perf_counter()
    out_dir = Path(out_dir).expanduser().absolute()
    out_dir.mkdir(parents=True, exist_ok=True)
    items = plan_items(specs, out_dir)
    man_path = Path(manifest).absolute() if manifest else out_dir / "manifest.jsonl"
    old = {r["input"]: r for r in read_manifest(man_path)}
    man = Manifest(man_path, [it.input for it in items])
    prog = _Progress(len(items), progress)
    counts: dict = {}

    def record(row: dict, write: bool = True) -> None:
        man.set(row, write)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        prog.update(row)

    todo = []
    for it in items:
        if not force and output_is_valid(it.output):
            prev = old.get(it.input, {})
            row = {**prev, "input": it.input, "output": it.output, "status": "skipped",
                   "seconds": prev.get("seconds"), "error": None}
            record(row, write=False)  # one manifest write after the whole check, not one per item
        else:
            _remove_temporaries(it.output)  # left by a killed earlier run
            todo.append({"input": it.input, "output": it.output, "options": dict(options or {})})
    man.write()
    interrupted = False
    try:
        if todo:
            if ray_address is not None:
                from .ray_backend import run_ray

                run_ray(todo, record, address=ray_address, num_cpus=cpus_per_task, num_gpus=gpus_per_task,
                        retries=retries, local_cpus=max(1, workers) if workers > 1 else None)
            else:
                from .local import run_local

                run_local(todo, max(1, min(workers, len(todo))), retries, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        man.close()
        prog.close()
    rows = [man.rows[i] for i in man.order if i in man.rows]
    res = BatchResult(rows=rows, manifest=str(man_path), seconds=time.perf_counter() - t0, interrupted=interrupted,
                      counts=dict(counts))
    if interrupted:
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
    rate = len(done) / res.seconds * 60 if res.seconds > 0 and done else 0.0
    frames = sum(int(r.get("frames") or 0) for r in done)
    lines.append(f"wall {res.seconds:.1f} s, {rate:.1f} items/min refined, {frames} frames; manifest {res.manifest}")
    bad = [r for r in res.rows if r["status"] == "error"]
    if bad:
        lines.append("failed:")
        lines += [f"  {r['input']}: {r.get('error')}" for r in bad[:20]]
        if len(bad) > 20:
            lines.append(f"  ... and {len(bad) - 20} more (see the manifest)")
    return "\n".join(lines)
