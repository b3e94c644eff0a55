"""Options that one mode of ``refine`` would silently ignore, refused before any work (issue 24, "the seams").

Each check raises :class:`~htd_refine.core.errors.InputError` naming both flags and what to do instead, so
``refine`` and ``batch`` (once, before any item) exit 2 with nothing run. Options a mode honours, and those
whose help already says they do not apply there (``--iters`` counts Adam's steps: the LM solver runs to
convergence, ``--iters 0`` switches either off), are not refused; the table of every flag against
``--stream``, ``--track all`` and ``batch`` is in docs/batch.md ("Options in each mode").

:func:`check_modes` works on the typed :class:`~htd_refine.pipeline.options.RefineOptions`;
:func:`check_given` on the command line's parsed options (``vars(args)``), for the flags whose default cannot be
told from a given value once typed (``--latency``, ``--cue-gate``: None there when not given).
"""
from __future__ import annotations

from typing import Any, Mapping


def _refuse(msg: str) -> None:
    from ..core.errors import InputError

    raise InputError(msg)


def check_modes(o) -> None:
    """The combinations of ``o`` (:class:`RefineOptions`) where one option would be dropped without a word."""
    s, r, b, c = o.solve, o.read, o.body, o.cues
    if s.stream:
        if r.track == "all":
            _refuse("--track all --stream: --stream refines one track; pass a --track id, or drop --stream")
        if s.solver != "lm":
            _refuse(f"--stream --solver {s.solver}: the streaming refiner solves each window with the converged lm "
                    "solver (bounded latency); drop --solver, or drop --stream for the Adam schedule offline")
        if s.window != "auto":
            _refuse(f"--stream --window {s.window}: the streaming refiner cuts its own sliding windows from "
                    "--latency; drop --window, or drop --stream")
        if s.camera_refine == "on":
            _refuse("--stream --camera-refine on: streamed windows keep the input camera (a window's corrections "
                    "would not carry to the next window's pinned frames); drop one of the two")
    if r.track == "all" and s.camera_refine == "on":
        _refuse("--track all --camera-refine on: the people share one camera, which is not refined per person; "
                "drop --camera-refine on, or pass a --track id")
    if c.pva_model and c.spec not in ("auto", "pva"):
        _refuse(f"--pva-model with --cues {c.spec}: no PVA-Net runs with these cues; drop --pva-model, or use "
                "--cues auto|pva")
    if b.kind == "skeleton":
        for flag, v in (("--body-model", b.model), ("--coco-regressor", b.coco_regressor)):
            if v:
                _refuse(f"{flag} with --body skeleton (the default): the open body is built in; pass --body "
                        "smpl|smplh|smplx with the model file")


def check_given(o: Mapping[str, Any]) -> None:
    """The checks that need to know whether a flag was given at all (``o``: the parsed command line)."""
    g = o.get
    if g("latency") is not None and not g("stream"):
        _refuse(f"--latency {g('latency')} without --stream: the latency is the streaming refiner's; add --stream, "
                "or drop --latency")
    spec = g("cues") or "auto"
    if g("cue_gate") is not None and spec not in ("auto", "pva"):
        _refuse(f"--cue-gate {g('cue_gate')} with --cues {spec}: the gates weight PVA-Net's own cues; drop "
                "--cue-gate, or use --cues auto|pva")


__all__ = ["check_modes", "check_given"]
