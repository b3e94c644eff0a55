"""The typed values of a refine job: what to read, which body, which cues, how to solve, where to run.

``htd-refine refine``'s options, grouped. Every field has the command line's default, so
``RefineJob("hmr4d_results.pt", "out.npz")`` is ``htd-refine refine hmr4d_results.pt -o out.npz``.
:func:`options_from_cli` turns the command line's parsed options (``vars(args)``, or the dict
``htd-refine batch`` hands to each item) into these values; nothing below this module sees argparse.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Tuple, Union

from ..core.cue_gates import DEFAULT_CUE_GATE

#: A path as the caller gave it (kept as given: messages and reports print it unchanged).
PathLike = Union[str, "os.PathLike[str]"]
#: ``--track``: None (the longest track), a track id, or "all" (every track, one world).
Track = Union[None, int, str]


@dataclass(frozen=True)
class ReadOptions:
    """How the input is read (:func:`htd_refine.io.readers.read_input`) and completed before refining."""

    format: str = "auto"                       #: auto, gvhmr, tram, wham, human3r, npz
    track: Track = None                        #: None: the longest track; an id; "all": every track
    fps: Optional[float] = None                #: override the input's frame rate (frames/s)
    orig_size: Optional[Tuple[int, int]] = None  #: original video (width, height) in px (Human3R)
    long_gaps: str = "longest"                 #: gaps > 5 frames: "longest" segment or "refuse"
    camera: Optional[PathLike] = None          #: camera trajectory file of another method (TRAM camera.npy, npz)
    video: Optional[PathLike] = None           #: the input's video, or "auto" (beside the input)
    keypoints_from: str = "auto"               #: auto | input | video


@dataclass(frozen=True)
class BodyOptions:
    """Which body model (:func:`htd_refine.body.make_body`)."""

    kind: str = "skeleton"                     #: skeleton (the open body) | smpl | smplh | smplx
    model: Optional[PathLike] = None           #: SMPL-family model file (.npz/.pkl) for kind != skeleton
    coco_regressor: Optional[PathLike] = None  #: (17, V) COCO-17 joint regressor for SMPL bodies
    height: Optional[float] = None             #: the subject's standing height (m): fixes the stature


@dataclass(frozen=True)
class CueOptions:
    """Where the 2D cues come from."""

    spec: str = "auto"                         #: auto (PVA-Net, else the keypoints) | pva | none | a cues npz path
    pva_model: Optional[PathLike] = None       #: PVA-Net checkpoint (default: the shipped model)
    gate: str = DEFAULT_CUE_GATE  #: core.cue_gates.CUE_GATES (htd_refine.cues.gate)


@dataclass(frozen=True)
class SolveOptions:
    """The optimisation (:class:`htd_refine.optim.RefineConfig` is built from these by
    :func:`htd_refine.pipeline.steps.refine_config`)."""

    solver: str = "lm"                         #: lm (converged banded LM) | adam (the paper's schedule)
    iters: int = 1500                          #: Adam iterations; 0 = no optimisation (either solver)
    postproc: bool = True                      #: contact post-processing and IK
    #: the opt-in soft contact / ground term of the LM energy (issue 21). Round 8 measured it as the default and did
    #: not take it: the 1,000-frame walk, whose feet are hardly ever planted, cost 1.73x the CPU, and every refine
    #: output moved by up to 56 mm on a setting not yet held out on a clean seed (docs/optimizer.md, round 8)
    #: ``"velocity"`` is the term's velocity part alone (:meth:`ContactEnergyConfig.velocity`, round 10), ``"on"``
    #: both parts, ``"off"`` none
    contact_energy: str = "off"
    use_vel: bool = True                       #: the velocity term E_V
    use_acc: bool = True                       #: the acceleration term E_A
    scale_calibration: bool = True             #: camera scale calibration
    camera_smoothing: Union[str, float] = "auto"  #: "auto" or a Gaussian sigma in frames (0 = off)
    camera_refine: str = "auto"                #: auto | on | off
    ground: Union[str, float, None] = "auto"   #: "auto", None (no ground) or a level height y in metres
    window: Union[str, int] = "auto"           #: "auto", "off" or N frames per window
    stream: bool = False                       #: the bounded-latency streaming refiner
    latency: float = 1.0                       #: stream: seconds from a frame's arrival to its output


@dataclass(frozen=True)
class RuntimeOptions:
    """Where and how loudly it runs."""

    device: str = "cpu"                        #: torch device
    #: CPU threads: N (torch's threads; 2 or more run the solver's two halves at once), "auto" (the CLI's
    #: default: torch on 1, the halves at once where the process may use 2 cores, :func:`.steps.auto_halves`)
    #: or None (leave torch's and the halves' settings). The answer is the same bits whatever it is.
    threads: Optional[Union[int, str]] = None
    progress: bool = True                      #: progress bars and progress lines (on stderr)


@dataclass(frozen=True)
class RefineOptions:
    """Every option of a refine job, grouped."""

    read: ReadOptions = field(default_factory=ReadOptions)
    body: BodyOptions = field(default_factory=BodyOptions)
    cues: CueOptions = field(default_factory=CueOptions)
    solve: SolveOptions = field(default_factory=SolveOptions)
    runtime: RuntimeOptions = field(default_factory=RuntimeOptions)


@dataclass(frozen=True)
class RefineJob:
    """One input to refine: its path, where the results go, the options.

    output: the refined npz (one person; with ``options.read.track == "all"`` the people layout of
    :mod:`htd_refine.io.people`), or None to keep the result in memory only. report: a JSON report
    (energies, history, camera, feet), or None. force: allow an output to replace an input file.
    """

    input: PathLike
    output: Optional[PathLike] = None
    report: Optional[PathLike] = None
    options: RefineOptions = field(default_factory=RefineOptions)
    force: bool = False

    @property
    def all_tracks(self) -> bool:
        """True when every track of the input is refined together (``--track all``)."""
        return self.options.read.track == "all"


def options_from_cli(o: Mapping[str, Any]) -> RefineOptions:
    """The options ``htd-refine refine`` parsed (argparse destinations: ``vars(args)``, or the dict
    ``htd-refine batch`` passes to each item) as typed values; a missing key takes the default, and so does
    ``latency`` / ``cue_gate`` None (the command line's "not given": :func:`htd_refine.pipeline.seams.check_given`)."""
    d = RefineOptions()
    g = o.get
    size = g("orig_size")
    read = ReadOptions(format=g("format", d.read.format), track=g("track", d.read.track), fps=g("fps"),
                       orig_size=tuple(size) if size else None, long_gaps=g("long_gaps", d.read.long_gaps),
                       camera=g("camera"), video=g("video"),
                       keypoints_from=g("keypoints_from", d.read.keypoints_from) or "auto")
    body = BodyOptions(kind=g("body", d.body.kind), model=g("body_model"), coco_regressor=g("coco_regressor"),
                       height=g("height"))
    cues = CueOptions(spec=g("cues", d.cues.spec), pva_model=g("pva_model"), gate=g("cue_gate") or d.cues.gate)
    wo_both = bool(g("wo_vel_acc", False))
    solve = SolveOptions(solver=g("solver", d.solve.solver), iters=g("iters", d.solve.iters),
                         postproc=not g("no_postproc", False), contact_energy=contact_mode(g("contact_energy")),
                         use_vel=not (g("wo_vel", False) or wo_both),
                         use_acc=not (g("wo_acc", False) or wo_both),
                         scale_calibration=not g("no_scale_calibration", False),
                         camera_smoothing=g("camera_smoothing", d.solve.camera_smoothing),
                         camera_refine=g("camera_refine", d.solve.camera_refine), ground=g("ground", d.solve.ground),
                         window=g("window", d.solve.window), stream=bool(g("stream", False)),
                         latency=d.solve.latency if g("latency") is None else g("latency"))
    runtime = RuntimeOptions(device=g("device", d.runtime.device), threads=g("threads"), progress=not g("quiet", False))
    return RefineOptions(read=read, body=body, cues=cues, solve=solve, runtime=runtime)


def job_from_cli(o: Mapping[str, Any]) -> RefineJob:
    """A :class:`RefineJob` from ``refine``'s parsed options (``input``, ``out``, ``report``, ``force``, the rest)."""
    from .seams import check_given

    check_given(o)  # a flag the options' mode would ignore: refused here, where "not given" is still known
    return RefineJob(input=o["input"], output=o.get("out"), report=o.get("report"), options=options_from_cli(o),
                     force=bool(o.get("force", False)))


#: ``--contact-energy``'s values (:func:`htd_refine.pipeline.steps.contact_setting` maps them to a setting)
CONTACT_MODES = ("off", "velocity", "on")


def contact_mode(v) -> str:
    """``--contact-energy``'s value as one of :data:`CONTACT_MODES`: True (a bare flag, or a caller's
    ``SolveOptions(contact_energy=True)`` from before round 10) is "on"; False / None (not given) "off"."""
    if v is None or isinstance(v, bool):
        return "on" if v else "off"
    mode = str(v).lower()
    if mode not in CONTACT_MODES:
        from ..core.errors import InputError

        raise InputError(f"--contact-energy {v}: must be one of {', '.join(CONTACT_MODES)}")
    return mode
