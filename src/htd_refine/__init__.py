"""htd-refine: refine monocular human motion with high-order temporal dynamics (HTD-Refine, CVPR 2026).

The library in four calls (docs/api.md)::

    import htd_refine as htd
    res = htd.refine_file(htd.RefineJob("run/hmr4d_results.pt", "refined.npz"))  # GVHMR, TRAM, WHAM, Human3R, npz
    print(res.metrics)                                    # energies, scale, feet metrics, guard verdict
    htd.write_output("refined.bvh", res.sequence)         # BVH, GLB, AMASS npz, GVHMR/WHAM-style files

Pipeline, one subpackage per stage: ``body`` (body models), ``io`` (readers, writers),
``cues`` (PVA-Net and cue files), ``optim`` (initialization, energy, optimizer,
post-processing), ``pipeline`` (a refine job, typed: what the CLI and ``batch`` run),
``metrics``, ``mocap`` and ``bench`` (benchmark on motion capture), ``viz`` (plots), ``cli``.
Conventions are stated once in :mod:`htd_refine.conventions`. Names below resolve lazily:
``import htd_refine`` loads no torch.
"""
from __future__ import annotations

from .core.lazy import lazy_names

__version__ = "0.1.0"

#: public name -> module that defines it (no import here, not even under TYPE_CHECKING: every module that
#: reads ``htd_refine.__version__`` would otherwise depend on the top layer, for import-linter too)
_NAMES = {
    "RefineJob": "pipeline.options", "RefineOptions": "pipeline.options", "ReadOptions": "pipeline.options",
    "BodyOptions": "pipeline.options", "CueOptions": "pipeline.options", "SolveOptions": "pipeline.options",
    "RuntimeOptions": "pipeline.options", "refine_file": "pipeline.run", "RefineFileResult": "pipeline.results",
    "PersonResult": "pipeline.results", "CameraFacts": "pipeline.results",
    "read_input": "io.readers", "read_all_tracks": "io.readers", "write_output": "io.writers",
    "MotionSequence": "sequence", "plot_dynamics": "viz.plots",
}

__all__ = ["__version__", *sorted(_NAMES)]


__getattr__, __dir__ = lazy_names(__name__, _NAMES, globals(), __all__)
