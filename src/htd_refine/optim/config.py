"""What :func:`htd_refine.optim.refine.refine` is asked to do: :class:`RefineConfig` and its groups.

The settings come in groups, one per stage: the solver (:class:`SolverConfig`), the energy
(:class:`EnergyConfig`), the camera policy (:class:`CameraConfig`), the scale calibration
(:class:`ScaleConfig`) and the streaming windows (:class:`StreamingConfig`); the post-processing's
are :class:`~htd_refine.optim.postproc.PostprocConfig`. Defaults are the paper's.

What is saved or reported (``RefineResult.config``, the refine report's ``config``) stays the flat
dictionary it was before the grouping (:meth:`RefineConfig.as_dict`, :data:`FLAT_FIELDS`), so reports
written before and after compare key for key.
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Optional, Union

import torch

from .energy import EnergyWeights
from .energy_contact import ContactEnergyConfig
from .postproc import PostprocConfig
from .solver_lm import LMSettings

SOLVERS = ("adam", "lm")


@dataclass
class SolverConfig:
    """How the energy is minimised.

    ``method`` "lm" (default): banded Gauss–Newton / Levenberg–Marquardt run to convergence
    (:mod:`.solver_lm`, settings in ``lm``): the same energy, ends ≈ 0.4 % below Adam-1500's and
    no benchmark metric worse beyond seed noise (docs/benchmark.md), 15–20× faster.
    "adam": the paper's schedule (``iters``, ``lr``, ``warmup``, ``decay_at``, ``decay``), unchanged
    (the faithful mode). ``iters=0`` switches the optimisation off with either method.
    """

    method: str = "lm"
    lm: LMSettings = field(default_factory=LMSettings)
    iters: int = 1500
    lr: float = 1e-3
    warmup: int = 10
    decay_at: Optional[int] = None  # None: round(2/3 · iters), i.e. 1000 of 1500
    decay: float = 0.1
    log_every: int = 25  # Adam: refresh the progress line every this many iterations

    def decay_iteration(self) -> int:
        return self.decay_at if self.decay_at is not None else round(2 * self.iters / 3)

    def lr_at(self, it: int) -> float:
        """Learning rate of iteration ``it`` (0-based): linear warm-up, then one step decay."""
        lr = self.lr * min(1.0, (it + 1) / max(self.warmup, 1))
        return lr * self.decay if it >= self.decay_iteration() else lr


@dataclass
class EnergyConfig:
    """The energy's weights and which terms run.

    ``use_vel`` / ``use_acc`` / ``use_kp2d`` switch energy terms off for the Table 4 ablations
    (w/o vel, w/o acc, w/o vel & acc = both off).
    """

    weights: EnergyWeights = field(default_factory=EnergyWeights)
    #: Points E_jerk smooths (:data:`~htd_refine.optim.energy.JERK_POINT_SETS`): "all" = every
    #: skeleton joint + the 4 foot points (default), "all+coco17", or "coco17" (cue joints only).
    jerk_points: str = "all"
    use_vel: bool = True
    use_acc: bool = True
    use_kp2d: bool = True
    #: issue 21, round 3: the soft contact / ground term of the LM energy (:mod:`.energy_contact`; weight 0: off)
    contact: ContactEnergyConfig = field(default_factory=ContactEnergyConfig)


@dataclass
class CameraConfig:
    """The camera policy before and during refinement (:mod:`htd_refine.optim.camera`)."""

    #: Camera low-pass before refinement: "auto" (default) smooths only a camera recovered from
    #: the HMR's roots (``meta['camera'] == "from roots"``, σ = 3 frames) and leaves a given one
    #: untouched; a number forces that Gaussian σ in frames, 0 = off.
    smoothing: Union[str, float] = "auto"
    #: Joint camera refinement ("Joint camera refinement" in :mod:`htd_refine.optim.camera`):
    #: "auto" (default) refines per-frame camera translations ε_t together with the body only
    #: for a camera recovered from the HMR's roots; "off" never; "on" for any camera. A given
    #: camera under "auto" comes back bit-identical.
    refine: str = "auto"
    #: λ of the camera-correction prior ``λ/T Σ_t ‖ε_t‖²`` (m²; E_reg's λ is 1e4).
    refine_weight: float = 1e4
    #: λ of ε's depth component (along camera z); None = ``refine_weight``
    refine_depth_weight: Optional[float] = None
    #: a recovered camera whose centre stays within this distance (m) of its mean is a tripod: no
    #: hand shake to recover, so it is not refined (ε there only trades the init's own noise:
    #: TRAM-like static/roots benchmark cell FS 9.5 → 10.4 mm with it, docs/benchmark.md)
    min_travel_m: float = 0.02


@dataclass
class ScaleConfig:
    """The world-scale calibration (:mod:`htd_refine.optim.scale`, pre-processing, not an energy term).

    It runs whenever velocity cues exist and ``calibration`` is on."""

    calibration: bool = True
    mode: str = "layout"
    #: the keypoint-size scale's guard (:func:`~htd_refine.optim.scale.guard_keypoint_scale`); False = the gate
    #: before issue 25
    guard: bool = True
    #: after the solve, keep an applied scale only when it lowers the solve's energy clearly
    #: (:mod:`~htd_refine.optim.scale_check`; one more solve when a scale was applied)
    energy_check: bool = True
    #: with ``energy_check``, on a short clip's moving camera: drop an applied scale when the planted feet slide
    #: clearly less without it (:mod:`~htd_refine.optim.scale_skate`)
    skate_check: bool = True
    #: on a short clip's moving camera: where a declined scale forced the robust start to remove all the depth,
    #: keep the uncalibrated run when its planted feet slide clearly less (:mod:`~htd_refine.optim.scale_declined`)
    declined_check: bool = True
    # the rejected ``nearer_check`` is a benchmark-only trial: :class:`~htd_refine.optim.scale_trials.ScaleTrials`


@dataclass
class StreamingConfig:
    """One window of a stream (:mod:`.streaming`, :mod:`.windowed`); the defaults are an offline solve."""

    #: the first ``fixed_frames`` frames are held exactly at the sequence's values (context for
    #: E_V/E_A/E_jerk; untouched by the solver and the contact IK). 0 = none.
    fixed_frames: int = 0
    #: Optional start of the optimisation (warm start): ``{"body_pose", "global_orient", "transl"}``
    #: arrays (T, ·); the energy's prior stays on the sequence. None = start at the sequence.
    warm_start: Optional[dict] = None
    #: a stream window (:mod:`.streaming`): the contact IK solves only the first ``ik_frames`` frames (the
    #: frames the window emits, a margin after them); the later ones keep the refined values, which the
    #: next window solves again. None = every frame. ``ik_ftol``: the IK's LM stopping tolerance (None: 1e-6).
    #: Not in the reports (:data:`FLAT_FIELDS`): an offline solve never sets them.
    ik_frames: Optional[int] = None
    ik_ftol: Optional[float] = None
    #: False in a stream window: the result's energies after the solve and after post-processing are not
    #: evaluated (``final`` / ``final_before_postproc`` empty; the stream reads only the motion). Not in the reports.
    report_energies: bool = True


#: The flat name of every setting (what ``RefineConfig.as_dict`` writes and the reports hold, the
#: order of the fields before the grouping) → its place: (group, field), or (field,) at the top level.
FLAT_FIELDS: dict[str, tuple[str, ...]] = {
    "solver": ("solver", "method"), "lm": ("solver", "lm"), "iters": ("solver", "iters"), "lr": ("solver", "lr"),
    "warmup": ("solver", "warmup"), "decay_at": ("solver", "decay_at"), "decay": ("solver", "decay"),
    "weights": ("energy", "weights"), "jerk_points": ("energy", "jerk_points"), "use_vel": ("energy", "use_vel"),
    "use_acc": ("energy", "use_acc"), "use_kp2d": ("energy", "use_kp2d"),
    "postproc": ("postproc",), "postproc_config": ("postproc_config",),
    "scale_calibration": ("scale", "calibration"),
    "camera_smoothing": ("camera", "smoothing"), "camera_refine": ("camera", "refine"),
    "camera_refine_weight": ("camera", "refine_weight"),
    "camera_refine_depth_weight": ("camera", "refine_depth_weight"),
    "camera_refine_min_travel_m": ("camera", "min_travel_m"),
    "scale_mode": ("scale", "mode"), "robust_start": ("robust_start",), "guard": ("guard",),
    "scale_guard": ("scale", "guard"), "device": ("device",), "dtype": ("dtype",), "progress": ("progress",),
    "log_every": ("solver", "log_every"), "fixed_frames": ("streaming", "fixed_frames"),
    "warm_start": ("streaming", "warm_start"), "contact_energy": ("energy", "contact"),
}


@dataclass
class RefineConfig:
    """Optimizer settings, by stage; defaults are the paper's.

    ``postproc=False`` is "w/o post-proc" (Table 4). ``device`` / ``dtype``: where and in what
    precision the parameters live (None = the body's); the body is moved there (``nn.Module.to``,
    in place).
    """

    solver: SolverConfig = field(default_factory=SolverConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    streaming: StreamingConfig = field(default_factory=StreamingConfig)
    postproc: bool = True
    postproc_config: PostprocConfig = field(default_factory=PostprocConfig)
    #: Robust start (:mod:`.robust_start`): "auto" (default) moves the init onto its keypoints in camera
    #: space when it projects more than ``START_GATE`` of the box height from them, then approaches the
    #: optimum through a Geman–McClure E_K (LM); "on" always does both; "off" never. A start within the gate
    #: is left bit for bit as it was.
    robust_start: str = "auto"
    #: Result guard (:mod:`.guard`): compare the result with the input on what the input can judge; retry
    #: with the robust settings, else fall back to the input, and say so (``RefineResult.guard``). False: off.
    guard: bool = True
    device: Optional[Union[str, torch.device]] = None
    dtype: Optional[torch.dtype] = None  # None: the body's dtype (float32 for the shipped bodies)
    progress: bool = True

    def get_flat(self, name: str):
        """The value of a setting by its flat name (:data:`FLAT_FIELDS`), e.g. ``"camera_refine"``."""
        obj = self
        for part in FLAT_FIELDS[name]:
            obj = getattr(obj, part)
        return obj

    def as_dict(self) -> dict:
        """The flat JSON-able dictionary of every setting (:data:`FLAT_FIELDS`), as reports hold it."""
        special = {"device": None if self.device is None else str(self.device), "dtype": str(self.dtype),
                   "warm_start": None if self.streaming.warm_start is None else "given"}
        out = {k: special[k] if k in special else _plain(self.get_flat(k)) for k in FLAT_FIELDS}
        if not self.energy.contact.active:  # off (the default): reports stay as they were before the term existed
            del out["contact_energy"]
        return out


def _plain(v):
    """What ``dataclasses.asdict`` makes of a field's value."""
    return asdict(v) if is_dataclass(v) else copy.deepcopy(v)
