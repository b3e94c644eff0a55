"""Batch refinement: many inputs → one output folder, a manifest, a local process pool or Ray.

* :mod:`.inputs`: expanding paths (an existing path is always itself), globs and ``@list.txt``
  files; de-duplicating; naming one output per input.
* :mod:`.manifest`: the JSON Lines manifest (one row per finished item), appended to, never truncated.
* :mod:`.item`: refining one input (runs in a worker process or a Ray task).
* :mod:`.local`: the process pool (spawn; a dead worker's item is retried).
* :mod:`.ray_backend`: one Ray task per input.
* :mod:`.run`: the driver (resume, progress, summary) behind ``htd-refine batch``.

This package sits below ``commands``: it calls :func:`htd_refine.pipeline.refine_file` once per
input, so the per-input pipeline (readers, cues, solver options, checks) is the one ``refine``
uses.
"""
from .inputs import BatchItem, expand_inputs, plan_items
from .manifest import Manifest, read_manifest
from .run import BatchResult, run_batch

__all__ = ["BatchItem", "expand_inputs", "plan_items", "Manifest", "read_manifest", "BatchResult", "run_batch"]
