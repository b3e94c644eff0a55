"""The steps of a refine job, each on typed options: check, run-time set-up, read, body, cues, solver config.

Notes for the user (a missing PVA-Net, an input without keypoints) go to a ``log`` callable, one
line each; nothing here prints.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

from .options import BodyOptions, CueOptions, PathLike, ReadOptions, RefineJob, RefineOptions, RuntimeOptions

Log = Callable[[str], None]


def _quiet(_line: str) -> None:
    return None


@dataclass(frozen=True)
class _JobFiles:
    """The files a job reads, under the attribute names :func:`htd_refine.io.atomic.check_outputs` looks for."""

    input: PathLike
    cues: Optional[str]
    camera: Optional[PathLike]
    video: Optional[PathLike]
    body_model: Optional[PathLike]
    coco_regressor: Optional[PathLike]
    pva_model: Optional[PathLike]
    force: bool


def check_options(o) -> None:
    """The checks of :class:`RefineOptions` that need no input (latency, --contact-energy's solver, the options a
    mode would ignore (:func:`htd_refine.pipeline.seams.check_modes`), the device):
    :class:`~htd_refine.core.errors.InputError` naming the flag. ``batch`` runs them once before any item, so a bad
    command line is exit 2 with nothing run, not one error per item."""
    from ..core.device import check_device
    from ..core.errors import InputError

    lat = o.solve.latency
    if o.solve.stream and not (lat > 0 and lat < float("inf")):  # NaN fails both
        raise InputError(f"--latency {lat}: must be a positive number of seconds")
    _check_contact_solver(o.solve)
    from .seams import check_modes

    check_modes(o)  # an option the mode would silently ignore (--stream --solver adam, ...): refused naming both
    check_device(o.runtime.device)


def _check_contact_solver(s) -> None:
    """--contact-energy needs the LM solver (``s``: :class:`SolveOptions`): InputError naming the flag otherwise."""
    from .options import contact_mode

    if contact_mode(s.contact_energy) != "off" and s.solver != "lm":
        from ..core.errors import InputError

        raise InputError("--contact-energy: the soft contact term is in the LM energy only; use --solver lm")


def contact_setting(mode: str):
    """The :class:`~htd_refine.optim.energy_contact.ContactEnergyConfig` of a ``--contact-energy`` value
    (:data:`~htd_refine.pipeline.options.CONTACT_MODES`, or a bool as before round 10)."""
    from ..optim.energy_contact import ContactEnergyConfig
    from .options import contact_mode

    make = {"off": ContactEnergyConfig, "velocity": ContactEnergyConfig.velocity, "on": ContactEnergyConfig.on}
    return make[contact_mode(mode)]()


def precheck(job: RefineJob) -> None:
    """Refuse unusable output/report paths and a bad device/PVA-Net model/latency before any reading or refining.

    The output and the report must be writable files, different from each other and (unless
    ``job.force``) from every input of the job (:func:`htd_refine.io.atomic.check_outputs`).
    """
    from ..io.atomic import check_outputs

    o = job.options
    shipped = []
    if o.cues.spec in ("auto", "pva") and not o.cues.pva_model:
        from ..cues.predict import shipped_model_path

        shipped = [shipped_model_path()]  # the default PVA-Net is an input too
    files = _JobFiles(input=job.input, cues=o.cues.spec, camera=o.read.camera, video=o.read.video,
                      body_model=o.body.model, coco_regressor=o.body.coco_regressor, pva_model=o.cues.pva_model,
                      force=job.force)
    check_outputs(files, [("-o", job.output), ("--report", job.report)], extra_inputs=shipped)
    if o.cues.pva_model:  # a bad model file is named first, even where the cues mode would not run it
        from ..cues.pva.checkpoint import check_model_file  # builds the network it describes (meta device first)

        check_model_file(o.cues.pva_model)
    check_options(o)
    if o.body.height is not None:  # a library caller's RefineJob: the CLI's --height checks it when parsing
        from ..core.errors import InputError
        from ..core.stature import check_height

        try:
            check_height(o.body.height, "height")
        except ValueError as e:
            raise InputError(str(e)) from None


def auto_halves() -> int:
    """The solver's halves for ``--threads auto``: 2 where this process may run on two or more cores and one of
    them looks free (the 1-minute load average below ``cores − 0.5``), else 1.

    Why the load: the halves give the same bits either way, but a second thread only pays on a free core. On this
    2-core host, 1,000 frames end to end: 1.81 s wall with two threads against 2.21 s with one at load 1.1–1.4, and
    in process at load 2.2 (another job on the other core) 1.61 s against 1.30 s, with 15 % more CPU (docs/long.md,
    round 10)."""
    import os

    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        cores = os.cpu_count() or 1
    if cores < 2:
        return 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average here: trust the cores
        return 2
    return 2 if load < cores - 0.5 else 1


def apply_runtime(runtime: RuntimeOptions) -> None:
    """Check the device (a clean error for cudaX, or cuda without CUDA, before any work) and set torch's threads.

    Two or more threads (or ``auto`` on two cores) also run the CPU factorisation's two ends and the assembly's two
    halves at once (optim/blocktri_split.py, gn_halves.py); one thread runs the same halves in turn: the same bits.
    ``auto`` keeps torch on one thread: the solver pins it to one anyway (its many small ops), and the other stages
    then cannot round differently either."""
    import torch

    from ..core.device import check_device
    from ..optim.blocktri_split import set_halves

    check_device(runtime.device)
    if runtime.threads == "auto":
        torch.set_num_threads(1)
        set_halves(auto_halves())
    elif runtime.threads and runtime.threads > 0:
        torch.set_num_threads(runtime.threads)
        set_halves(runtime.threads)


def read_sequence(path: PathLike, read: ReadOptions):
    """Read one person of the input at ``path`` into a :class:`~htd_refine.sequence.MotionSequence`."""
    from ..io.readers import read_input

    return read_input(path, format=read.format, track=read.track, fps=read.fps,
                      image_size=tuple(read.orig_size) if read.orig_size else None, long_gaps=read.long_gaps)


def read_tracks(path: PathLike, read: ReadOptions) -> list:
    """Every track of the input at ``path`` (longest first)."""
    from ..io.readers import read_all_tracks

    return read_all_tracks(path, format=read.format, fps=read.fps,
                           image_size=tuple(read.orig_size) if read.orig_size else None, long_gaps=read.long_gaps)


def make_body(body: BodyOptions, family: str, device: str = "cpu"):
    """The body model ``body`` asks for (the open skeleton takes the input's ``family``), on ``device``."""
    from ..body import make_body as _make_body

    kw = {}
    if body.kind != "skeleton" and body.coco_regressor:
        kw["coco_regressor"] = body.coco_regressor
    b = _make_body(body.kind, family=family if body.kind == "skeleton" else body.kind, model_path=body.model, **kw)
    return b.to(device)


def cue_camera(seq, camera_smoothing):
    """``(R_w2c, t_w2c)`` the optimiser will refine ``seq`` with (its camera policy, :mod:`htd_refine.optim.camera`),
    or None when the policy leaves the camera as it is. A camera-aware PVA-Net predicts its cues in this camera."""
    if camera_smoothing is None:
        return None
    from ..optim.camera import policy_camera

    return policy_camera(seq, camera_smoothing)


def resolve_cues(cues: CueOptions, seq, device: str = "cpu", body=None, video: Optional[PathLike] = None,
                 log: Log = _quiet, camera_smoothing=None):
    """``(Cues, kind)`` for a sequence from ``cues.spec``: auto | pva | none | path of a cues npz.

    kind: "pva" (PVA-Net on the input's keypoints), "kp2d" (the keypoints alone), "none" or "file".
    video: the job's video option (only to word the note for an input without keypoints).
    camera_smoothing: the job's camera policy (None = the input's camera): a camera-aware PVA-Net then
    predicts in the camera the optimiser refines with (:func:`cue_camera`).
    """
    from ..cues.cues import Cues, cues_from_sequence, load_cues_npz

    spec = cues.spec
    if spec == "none":
        return Cues(fps=seq.fps), "none"
    if spec in ("auto", "pva"):
        if seq.kp2d is not None:
            try:
                from ..cues.predict import predict_cues

                cam = cue_camera(seq, camera_smoothing)
                c = predict_cues(seq, model_path=cues.pva_model, device=device, body=body, camera=cam, gate=cues.gate)
                return c, "pva"
            except (ImportError, FileNotFoundError) as e:
                if spec == "pva":
                    raise
                log(f"note: PVA-Net unavailable ({e}); using the input's 2D keypoints without vel/acc")
            return cues_from_sequence(seq), "kp2d"
        if spec == "pva":
            from ..core.errors import InputError

            raise InputError(f"{seq.meta.get('source', 'input')}: --cues pva needs 2D keypoints in the input "
                             "(field 'kp2d')")
        hint = ("the person was not found in --video" if video
                else "pass --video VIDEO to detect keypoints in the input's video")
        log("note: the input has no 2D keypoints and no cues were given; refining with smoothness terms only "
            f"({hint})")
        return Cues(fps=seq.fps), "none"
    return load_cues_npz(spec), "file"


def refine_config(options: RefineOptions):
    """The :class:`~htd_refine.optim.RefineConfig` of a job (one person or every track): the one place it is built."""
    import torch

    from ..optim import CameraConfig, EnergyConfig, RefineConfig, ScaleConfig, SolverConfig
    from ..optim.postproc import PostprocConfig

    s = options.solve
    _check_contact_solver(s)
    return RefineConfig(
        postproc_config=PostprocConfig(ground=s.ground),
        solver=SolverConfig(method=s.solver, iters=s.iters),
        postproc=s.postproc,
        energy=EnergyConfig(use_vel=s.use_vel, use_acc=s.use_acc,
                            contact=contact_setting(s.contact_energy)),
        scale=ScaleConfig(calibration=s.scale_calibration),
        camera=CameraConfig(smoothing=s.camera_smoothing, refine=s.camera_refine),
        device=torch.device(options.runtime.device),
        progress=options.runtime.progress,
    )
