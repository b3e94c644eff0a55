"""Refining one batch item: :func:`htd_refine.pipeline.refine_file` on a job built from the batch's options.

Runs in a worker (process pool or Ray task); returns a manifest row and never raises for a bad
input: the error becomes the row's one-line ``error``. The job's notes and Python warnings become
the row's ``notes``. Output validation for resume lives here too.

Test hook: with ``HTD_REFINE_BATCH_CRASH=<substring>`` in the environment, the worker handling an
input whose path contains the substring dies (``os._exit(70)``) on its first attempt, exactly as a
killed worker would; a marker file ``.<name>.crashed`` in the output folder remembers the attempt.
With ``HTD_REFINE_BATCH_STARTED=<folder>``, a worker writes ``<folder>/<name>`` (its PID) as it
starts an item (tests that signal a batch mid-solve).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

#: Arrays a finished output must hold (``refine`` writes them all).
REQUIRED_OUTPUT = ("global_orient", "body_pose", "transl", "joints_world")
CRASH_ENV = "HTD_REFINE_BATCH_CRASH"
STARTED_ENV = "HTD_REFINE_BATCH_STARTED"


def output_is_valid(path) -> bool:
    """The output exists, is a readable npz with the fields ``refine`` writes, and its joints are finite.

    Cheap (one small array read): resuming checks ~100 outputs in well under a second.
    """
    p = Path(path)
    if not p.is_file():
        return False
    try:
        with open(p, "rb") as f, np.load(f, allow_pickle=False) as z:
            if not all(k in z.files for k in REQUIRED_OUTPUT):
                return False
            j = z["joints_world"]
            return j.ndim == 3 and j.shape[0] > 0 and bool(np.isfinite(j).all())
    except Exception:
        return False


def _crash_hook(task: dict) -> None:
    started = os.environ.get(STARTED_ENV)
    if started:
        Path(started, Path(task["output"]).stem).write_text(str(os.getpid()))
    needle = os.environ.get(CRASH_ENV)
    if not needle or needle not in task["input"]:
        return
    out = Path(task["output"])
    marker = out.parent / f".{out.stem}.crashed"
    if marker.exists():
        return
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("crashed once on purpose (test hook)\n")
    os._exit(70)


def _one_line(e: BaseException) -> str:
    from ..core.errors import short_reason

    return short_reason(str(e), 500) or e.__class__.__name__


def key_figures(res) -> dict:
    """The manifest's figures from a :class:`~htd_refine.pipeline.RefineFileResult`."""
    if res.all_tracks:  # the people report; frames, cues and status over every person
        rep = res.report
        frames = int(sum(p.sequence.num_frames for p in res.people))
        cues = ",".join(p.cues for p in res.people)
        status = ",".join(p.guard_status for p in res.people)
    else:  # the optimiser's own report (the feet metrics of ``--report`` are not needed here)
        p = res.people[0]
        rep, frames, cues, status = p.refine.report(), p.input.num_frames, p.cues, p.guard_status
    cf = (rep.get("contact") or {}).get("contact_frames")
    return {
        "frames": rep.get("frames", frames), "fps": rep.get("fps"), "cues": cues,
        "iters": rep.get("iters"), "scale": rep.get("scale"),
        "energy_initial": (rep.get("energy_initial") or {}).get("total"),
        "energy_final": (rep.get("energy_final") or {}).get("total"),
        "contact_frames": int(sum(cf)) if cf else None, "refine_s": rep.get("wall_time_s"),
        # refine's own verdict on the item: the result guard's status (optim/guard.py)
        "refine_status": status if isinstance(status, str) else None,
    }


def job_for(task: dict):
    """The :class:`~htd_refine.pipeline.RefineJob` of a task: its input and output, refine's options (quiet, no report).

    ``task['options']``: a :class:`~htd_refine.pipeline.RefineOptions`, or refine's parsed options as a dict.
    """
    from dataclasses import replace

    from ..pipeline.options import RefineJob, RefineOptions, options_from_cli

    opts = task.get("options")
    if not isinstance(opts, RefineOptions):
        opts = options_from_cli(dict(opts or {}))
    rt = opts.runtime
    # workers run one item per core: ``auto`` gives each item one thread (the same answer: the halves run in turn)
    opts = replace(opts, runtime=replace(rt, progress=False, threads=1 if rt.threads == "auto" else rt.threads))
    return RefineJob(input=task["input"], output=task["output"], report=None, options=opts)


def run_item(task: dict) -> dict:
    """Refine ``task['input']`` into ``task['output']`` with ``task['options']`` (see :func:`job_for`).

    Returns a manifest row (``status`` ok or error). The job's notes and warnings are kept
    (``notes``: up to 5 lines) so many workers do not interleave on the terminal.
    """
    import warnings

    from ..core.errors import InputError
    from ..pipeline.run import refine_file

    _crash_hook(task)
    t0 = time.perf_counter()
    row = {"input": task["input"], "output": task["output"], "attempts": task.get("attempt", 1)}
    lines: list = []
    try:
        if os.path.realpath(task["input"]) == os.path.realpath(task["output"]):
            raise InputError(f"{task['input']}: the output would overwrite the input")
        job = job_for(task)
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda m, c, f, n, file=None, line=None: lines.extend(  # noqa: E731
                warnings.formatwarning(m, c, f, n, line).splitlines())
            res = refine_file(job, log=lambda s: lines.extend(s.splitlines()))
        lines.extend(ln for w in res.warnings for ln in w.splitlines())
        if not output_is_valid(task["output"]):
            raise RuntimeError(f"{task['output']}: refine finished but the output does not validate")
        row.update(status="ok", error=None, **key_figures(res))
    except (InputError, FileNotFoundError) as e:
        row.update(status="error", error=_one_line(e))
    except Exception as e:  # a bug or a numerical failure on this input: record it, keep the batch going
        row.update(status="error", error=f"{e.__class__.__name__}: {_one_line(e)}")
    row["seconds"] = time.perf_counter() - t0
    notes = [ln for ln in lines if ln.strip()]
    if notes:
        row["notes"] = notes[:5]
    return row
