"""What a refine job returns: per person, the refined motion and its cues; the camera facts; the report."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, List, Optional


@dataclass(frozen=True)
class CameraFacts:
    """Where the camera came from and what was done to it (the optimiser's camera info, typed).

    ``info`` keeps the optimiser's dict as it reported it: the report's ``"camera"`` entry.
    """

    #: e.g. "given", "from roots" (:func:`htd_refine.optim.camera.camera_source`)
    source: Optional[str] = None
    smoothing: Optional[str] = None                #: the smoothing setting ("auto" or a sigma)
    smoothing_sigma_frames: float = 0.0            #: Gaussian sigma actually applied, in frames (0: untouched)
    file: Optional[str] = None                     #: the camera file the motion was re-expressed in (``--camera``)
    refine: Optional[str] = None                   #: the joint camera refinement setting (auto | on | off)
    refined: Optional[bool] = None                 #: whether the camera translations were refined with the body
    correction_rms_mm: Optional[float] = None      #: joint refinement: RMS of the translation corrections (mm)
    frames: Optional[int] = None                   #: every track: frames of the shared camera
    info: dict = field(default_factory=dict, compare=False)

    @classmethod
    def from_info(cls, info: Optional[dict], frames: Optional[int] = None) -> "CameraFacts":
        i = dict(info or {})
        return cls(source=i.get("camera_source"), smoothing=i.get("camera_smoothing"),
                   smoothing_sigma_frames=i.get("camera_smoothing_sigma_frames", 0.0), file=i.get("camera_file"),
                   refine=i.get("camera_refine"), refined=i.get("camera_refined"),
                   correction_rms_mm=i.get("camera_correction_rms_mm"), frames=frames, info=i)

    def describe(self) -> str:
        """The one line ``refine`` prints about the camera."""
        source = self.source if self.source is not None else "?"
        return (f"camera: {source}" + (f" from {self.file}" if self.file else "")
                + f"; smoothing {self.smoothing if self.smoothing is not None else '?'}: "
                + (f"sigma {self.smoothing_sigma_frames:g} frames" if self.smoothing_sigma_frames else "untouched"))


@dataclass
class PersonResult:
    """One refined person.

    sequence: the refined :class:`~htd_refine.sequence.MotionSequence`; input: the sequence as it was
    refined (after ``--camera``, video keypoints and the shape estimate); joints_world / coco17_world /
    feet_world: the body's points of the result in the world frame (numpy, metres).
    """

    sequence: Any
    input: Any
    cues: str                                      #: "pva", "kp2d", "none" or "file"
    keypoints: dict                                #: where the 2D keypoints came from
    refine: Any                                    #: the optimiser's :class:`~htd_refine.optim.RefineResult`
    joints_world: Any = None
    coco17_world: Any = None
    feet_world: Any = None
    shape_note: Optional[str] = None               #: a line when the input's shape could not be used
    track: Any = None
    warning: Optional[str] = None                  #: the result guard's warning line, None when it passed

    @property
    def guard_status(self) -> str:
        """The result guard's verdict (:mod:`htd_refine.optim.guard`): ok, fallback, ... or "off"."""
        return self.refine.guard.get("status", "off")

    @property
    def ground(self) -> Optional[dict]:
        """The ground the post-processing used (height_m, normal, method, tilt_deg, used), or None."""
        return self.refine.contact.get("ground")


@dataclass
class RefineFileResult:
    """What :func:`htd_refine.pipeline.refine_file` returns.

    people: one :class:`PersonResult` (several with ``--track all``); camera: the camera facts (the
    shared camera with ``--track all``); report: what ``--report`` writes (built on first use);
    notes: every note logged on the way.
    """

    people: List[PersonResult]
    camera: CameraFacts
    scale: float
    wall_time_s: float
    all_tracks: bool = False
    notes: List[str] = field(default_factory=list)
    output: Any = None
    report_path: Any = None
    _report_builder: Optional[Callable[[], dict]] = field(default=None, repr=False)
    _report: Optional[dict] = field(default=None, repr=False)

    @property
    def warnings(self) -> List[str]:
        """The result guard's warning lines, one per person it did not pass."""
        return [p.warning for p in self.people if p.warning]

    @property
    def sequence(self):
        """The refined sequence of the (first) person."""
        return self.people[0].sequence

    @property
    def report(self) -> dict:
        """The report ``--report`` writes: energies, iterations, scale, camera, timings, feet metrics (one person)."""
        if self._report is None and self._report_builder is not None:
            self._report = self._report_builder()
        return self._report or {}

    @property
    def metrics(self) -> dict:
        """Key figures of the report: frames, iterations, scale, initial/final energy, feet metrics (one person)."""
        rep = self.report
        if self.all_tracks:
            return {"people": len(self.people), "scale": rep.get("scale"),
                    "guard": [p.guard_status for p in self.people]}
        return {"frames": rep.get("frames"), "iters": rep.get("iters"), "scale": rep.get("scale"),
                "energy_initial": (rep.get("energy_initial") or {}).get("total"),
                "energy_final": (rep.get("energy_final") or {}).get("total"),
                "feet_input": (rep.get("feet") or {}).get("input"),
                "feet_refined": (rep.get("feet") or {}).get("refined"),
                "guard": self.people[0].guard_status}


def ground_fields(ground: "dict | None", feet, fps: float) -> dict:
    """npz fields of the ground (``ground_height`` m, ``ground_normal`` (3,), ``ground_method``, ``ground_used``):
    the post-processing's; without one (``--no-postproc``) a fit to the output's feet, not used; none with
    ``--ground none``."""
    import numpy as np

    if not ground:
        from ..metrics.feet import fit_ground

        ground = {**fit_ground(np.asarray(feet, np.float64), fps).as_dict(), "used": False}
    if ground.get("method") == "none":
        return {"ground_method": np.str_("none"), "ground_used": np.bool_(False)}
    return {"ground_height": np.float64(ground["height_m"]), "ground_normal": np.asarray(ground["normal"], np.float64),
            "ground_method": np.str_(ground["method"]), "ground_used": np.bool_(ground.get("used", False))}


def feet_report(init_feet, refined_feet, fps: float) -> dict:
    """Feet metrics (htd_refine.metrics.feet) of the input and of the result, against the input (no GT here):
    the ground is a fit to the input's planted feet, pops count refined foot points faster than 0.2 m/s where the
    input's are slower than 0.1 m/s."""
    import numpy as np

    from ..metrics.feet import feet_metrics, fit_ground

    f0, f1 = np.asarray(init_feet, np.float64), np.asarray(refined_feet, np.float64)
    g = fit_ground(f0, fps)
    clean = lambda d: {k: (float(v) if np.isfinite(v) else None) for k, v in d.items()}  # noqa: E731
    return {"reference": "input", "ground": g.as_dict(), "input": clean(feet_metrics(f0, f0, g, fps)),
            "refined": clean(feet_metrics(f1, f0, g, fps))}
