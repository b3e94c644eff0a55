"""The refine pipeline as a library: a typed job in, a typed result out (what ``htd-refine refine`` runs).

>>> from htd_refine.pipeline import RefineJob, refine_file
>>> res = refine_file(RefineJob("run/hmr4d_results.pt", "refined.npz"))   # doctest: +SKIP
>>> res.metrics["energy_final"], res.camera.source                          # doctest: +SKIP

* :mod:`.options`: :class:`RefineJob` and its option groups (read, body, cues, solve, runtime);
  :func:`options_from_cli` maps the command line's options onto them.
* :mod:`.steps`: the steps on typed options: :func:`precheck`, :func:`read_sequence`,
  :func:`make_body`, :func:`resolve_cues`, :func:`refine_config` (the one place a job's
  :class:`~htd_refine.optim.RefineConfig` is built).
* :mod:`.keypoints`: keypoints from the input's video.
* :mod:`.run`: :func:`refine_file`, one person or every track.
* :mod:`.results`: :class:`RefineFileResult`, :class:`PersonResult`, :class:`CameraFacts`.

Layer: above ``optim``/``viz``, below ``batch`` and ``commands`` (both call it). Names resolve
lazily, so importing this package costs no torch.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy import lazy_names

_NAMES = {
    "RefineJob": "options", "RefineOptions": "options", "ReadOptions": "options", "BodyOptions": "options",
    "CueOptions": "options", "SolveOptions": "options", "RuntimeOptions": "options", "options_from_cli": "options",
    "job_from_cli": "options",
    "precheck": "steps", "apply_runtime": "steps", "read_sequence": "steps", "read_tracks": "steps",
    "make_body": "steps", "resolve_cues": "steps", "refine_config": "steps",
    "refine_file": "run",
    "RefineFileResult": "results", "PersonResult": "results", "CameraFacts": "results",
}

__all__ = sorted(_NAMES)

if TYPE_CHECKING:  # pragma: no cover
    from .options import (  # noqa: F401
        BodyOptions,
        CueOptions,
        ReadOptions,
        RefineJob,
        RefineOptions,
        RuntimeOptions,
        SolveOptions,
        job_from_cli,
        options_from_cli,
    )
    from .results import CameraFacts, PersonResult, RefineFileResult  # noqa: F401
    from .run import refine_file  # noqa: F401
    from .steps import apply_runtime, make_body, precheck, read_sequence, read_tracks, refine_config, resolve_cues  # noqa: F401


__getattr__, __dir__ = lazy_names(__name__, _NAMES, globals(), __all__)
