"""The names of the gates on PVA-Net's cues (``refine/bench --cue-gate``) and the default one.

Names only, pure Python: the CLI's parser lists them without importing torch or NumPy, and every default
(refine, bench, batch, ``--stream``, the library's options) reads :data:`DEFAULT_CUE_GATE` from here. What each
gate does is :func:`htd_refine.cues.gate.gate_cues` (docs/pva.md).
"""
from __future__ import annotations

#: the gates a user can choose, in the order the help lists them
CUE_GATES = ("off", "camera", "full-share", "adaptive", "consistent", "calibrated", "all")

#: the default since round 6 of issue 27: "consistent"'s camera part (round 5) times the fitted error model's
#: inverse-variance weights on both cues (:mod:`htd_refine.cues.error_model`, calibrated on held-out clips)
DEFAULT_CUE_GATE = "calibrated"
