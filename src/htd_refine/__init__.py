"""htd-refine: refine monocular human motion with high-order temporal dynamics (HTD-Refine, CVPR 2026).

Pipeline, one subpackage per stage: ``body`` (body models), ``io`` (readers, writers),
``cues`` (PVA-Net and cue files), ``optim`` (initialization, energy, optimizer,
post-processing), ``metrics``, ``mocap`` and ``bench`` (benchmark on motion capture),
``viz`` (plots), ``cli``. Conventions are stated once in :mod:`htd_refine.conventions`.
"""
__version__ = "0.1.0"
