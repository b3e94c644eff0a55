""":func:`refine_file`: one input file refined, one person or every track, outputs written, a typed result back.

The steps, in order: check the outputs and options; read; build the body; re-express in a
``--camera`` file's world; keypoints from the video; the shape estimate; cues; the solver
(one piece, windows, a stream, or every track in one world, :mod:`htd_refine.optim.multi`);
refuse non-finite output; write the npz and the report together (:func:`htd_refine.io.atomic.atomic_group`).
"""
from __future__ import annotations

from typing import Callable, Optional

from .options import RefineJob
from .results import CameraFacts, PersonResult, RefineFileResult, feet_report, ground_fields
from .steps import apply_runtime, make_body, precheck, read_sequence, read_tracks, refine_config, resolve_cues


class _Log:
    """Notes of a job: kept in order, and passed on to the caller's ``log`` as they come."""

    def __init__(self, log: Optional[Callable[[str], None]]):
        self.lines: list = []
        self._log = log

    def __call__(self, line: str) -> None:
        self.lines.append(line)
        if self._log is not None:
            self._log(line)


def refine_file(job: RefineJob, log: Optional[Callable[[str], None]] = None) -> RefineFileResult:
    """Refine ``job.input`` (one person, or every track with ``job.options.read.track == "all"``).

    Writes ``job.output`` and ``job.report`` when they are given (both or neither: a full disk
    leaves the old files). ``log`` receives each note as it comes (a missing PVA-Net, an input
    without keypoints, progress lines unless ``options.runtime.progress`` is False); the result keeps
    them too. Raises :class:`~htd_refine.core.errors.InputError` for a bad input or option, before
    any output is written.
    """
    precheck(job)
    notes = _Log(log)
    if job.all_tracks:
        return _refine_tracks(job, notes)
    return _refine_one(job, notes)


def _named(job: RefineJob):
    """What a non-finite result's error names: the output, or the input when nothing is written."""
    return job.output if job.output is not None else job.input


def _prepare(job: RefineJob, seqs, notes: _Log):
    """Body, ``--camera`` rebase, video keypoints and shape for the sequences of one input."""
    from ..optim.shape import shape_for_input
    from .keypoints import keypoints_from_video

    o = job.options
    body = make_body(o.body, seqs[0].family, o.runtime.device)
    if o.read.camera:
        from ..body.betas import rest_pelvis
        from ..io.camera_file import load_camera_file, rebase_on_camera

        cam = load_camera_file(o.read.camera)
        seqs = [rebase_on_camera(s, cam, rest_pelvis(body, s.betas)) for s in seqs]
    seqs, kp_infos = keypoints_from_video(seqs, job.input, o.read.video, o.read.keypoints_from, body,
                                          progress=o.runtime.progress, log=notes)
    g = o.solve.ground  # a level ground the user gave (--ground y=H): the floor evidence of the shape estimate
    given = float(g) if isinstance(g, (int, float)) and not isinstance(g, bool) else None
    shaped = [shape_for_input(s, body, height=o.body.height, ground=given) for s in seqs]  # shape from keypoints
    return body, [s for s, _ in shaped], kp_infos, [m for _, m in shaped]


def _solve_one(job: RefineJob, seq, body, cues, cue_kind: str):
    """The one-person solve: a stream, or one piece / windows (:func:`htd_refine.optim.windowed.refine_windowed`)."""
    s = job.options.solve
    cfg = refine_config(job.options)
    if s.stream:  # bounded latency: htd_refine.optim.streaming (PVA-Net per window)
        from dataclasses import replace as _replace

        from ..optim.stream_replay import replay_result

        result = replay_result(
            seq,
            body,
            "pva" if cue_kind == "pva" else cues,
            _replace(cfg, solver=_replace(cfg.solver, method="lm"), progress=False),
            latency_s=s.latency,
            pva_model=job.options.cues.pva_model,
            cue_gate=job.options.cues.gate,  # PVA-Net per window: the same gates as offline
        )
        if cfg.guard:  # the whole stream judged against the input (optim/guard.py)
            from ..optim import refine
            from ..optim.guard import guard_result

            result = guard_result(seq, body, cues, result, _replace(cfg, progress=False), refine=refine)
        return result
    from ..optim.windowed import refine_windowed

    return refine_windowed(seq, body, cues, cfg, window=s.window)  # one piece (refine()) up to 1,500 frames


def _smooths(solve) -> bool:
    """Whether the solve applies its camera policy (the optimiser's camera_step: iterations or post-processing)."""
    return bool(solve.iters is None or solve.iters > 0 or solve.postproc)


def _refine_one(job: RefineJob, notes: _Log) -> RefineFileResult:
    from ..body import pose_sequence
    from ..io.validate import check_finite_motion
    from ..optim.guard import warning_line

    o = job.options
    apply_runtime(o.runtime)
    seq = read_sequence(job.input, o.read)
    if not o.solve.stream:  # a one-piece solve that cannot fit is refused before any work
        from ..optim.windowed import check_fits

        check_fits(seq.num_frames, o.solve.window, o.solve.solver, str(job.input))
    body, (seq,), (kp_info,), (shape_msg,) = _prepare(job, [seq], notes)
    cues, cue_kind = resolve_cues(o.cues, seq, o.runtime.device, body, o.read.video, log=notes,
                                  camera_smoothing=o.solve.camera_smoothing if _smooths(o.solve) else None)
    result = _solve_one(job, seq, body, cues, cue_kind)
    out = pose_sequence(body, result.sequence)
    rs = result.sequence  # nothing non-finite is ever written (exit 2 instead, naming -o and the field)
    check_finite_motion(
        _named(job),
        "refined motion",
        rs,
        joints_world=out.joints,
        feet_world=out.feet,
    )
    person = PersonResult(
        sequence=rs,
        input=seq,
        cues=cue_kind,
        keypoints=kp_info,
        refine=result,
        joints_world=out.joints.cpu().numpy(),
        coco17_world=out.coco17.cpu().numpy(),
        feet_world=out.feet.cpu().numpy(),
        shape_note=shape_msg,
        track=seq.meta.get("track"),
    )

    def report() -> dict:
        rep = result.report()
        rep.update(
            input=str(job.input),
            cues=cue_kind,
            body=o.body.kind,
            keypoints=kp_info,
            shape=seq.meta.get("shape"),
            feet=feet_report(pose_sequence(body, seq).feet.cpu().numpy(), person.feet_world, seq.fps),
        )
        return rep

    camera = CameraFacts.from_info(result.camera)
    res = RefineFileResult(
        people=[person],
        camera=camera,
        scale=result.scale,
        wall_time_s=result.wall_time_s,
        notes=notes.lines,
        output=job.output,
        report_path=job.report,
        _report_builder=report,
    )
    _write_one(job, res, person, result, camera, rs, seq)
    # a guard fallback leaves a valid result (docs/optimizer.md, "Result guard"): a warning, not an error
    person.warning = warning_line(result.guard, str(job.input))
    return res


def _write_one(job: RefineJob, res: RefineFileResult, person: PersonResult, result, camera: CameraFacts, rs, seq):
    """The one-person npz and report, written together (a full disk leaves the old files)."""
    import numpy as np

    from ..io.atomic import atomic_group, save_json
    from ..io.npz import save_sequence_npz
    from ..optim.shape import shape_fields

    if job.report:
        res.report  # noqa: B018 (built before the write: -o and --report are written together)
    with atomic_group():  # -o and --report replace their targets together, or neither does (a full disk)
        if job.output is not None:
            save_sequence_npz(
                job.output,
                rs,
                joints_world=person.joints_world,
                coco17_world=person.coco17_world,
                feet_world=person.feet_world,
                camera_source=np.str_(camera.source or ""),
                camera_smoothing_sigma_frames=np.float64(camera.smoothing_sigma_frames),
                **ground_fields(person.ground, person.feet_world, seq.fps),
                **shape_fields(seq),
                guard_status=np.str_(result.guard.get("status", "off")),
                **({"camera_file": np.str_(camera.file)} if camera.file else {}),
            )
        if job.report:
            save_json(job.report, res.report)


def _write_tracks(job: RefineJob, out: RefineFileResult, res, cam, people: list) -> None:
    """The people npz (``cam``: the one shared camera) and report of every track, written together."""
    import numpy as np

    from ..io.atomic import atomic_group, save_json
    from ..io.people import save_people_npz
    from ..optim.shape import shape_fields

    with atomic_group():  # -o and --report together, or neither (a full disk)
        if job.output is not None:
            extras = [  # each person's shape and ground fields too, as the one-person npz has them
                {"joints_world": p.joints_world, "coco17_world": p.coco17_world, "feet_world": p.feet_world,
                 **ground_fields(p.ground, p.feet_world, p.sequence.fps), **shape_fields(p.input)}
                for p in people
            ]
            save_people_npz(
                job.output,
                [p.sequence for p in people],
                cam.frames,
                cam.R_w2c,
                cam.t_w2c,
                cam.K,
                extras,
                camera_source=np.str_(res.camera_info.get("camera_source", "")),
                camera_smoothing_sigma_frames=np.float64(res.camera_info.get("camera_smoothing_sigma_frames", 0.0)),
                guard_status=np.array([p.guard_status for p in people]),
            )
        if job.report:
            save_json(job.report, out.report)


def _refine_tracks(job: RefineJob, notes: _Log) -> RefineFileResult:
    """Every track of the input refined together in one world (one camera, one scale; :mod:`htd_refine.optim.multi`)."""
    from ..body import pose_sequence
    from ..io.validate import check_finite_motion
    from ..optim.guard import warning_line
    from ..optim.multi import refine_people

    o = job.options
    if o.solve.stream:
        from ..core.errors import InputError

        raise InputError(
            f"{job.input}: --stream refines one track; with --track all pass a --track id, or drop --stream"
        )
    apply_runtime(o.runtime)
    seqs = read_tracks(job.input, o.read)
    body, seqs, kp_infos, shape_msgs = _prepare(job, seqs, notes)
    cam_policy = o.solve.camera_smoothing if _smooths(o.solve) else None  # as one person: the solve's camera
    resolved = [resolve_cues(o.cues, s, o.runtime.device, body, o.read.video, log=notes, camera_smoothing=cam_policy)
                for s in seqs]
    cues, kinds = [c for c, _ in resolved], [k for _, k in resolved]
    progress = notes if o.runtime.progress else (lambda s: None)
    progress(f"{len(seqs)} people: tracks {[s.meta.get('track') for s in seqs]}")
    res = refine_people(seqs, body, cues, refine_config(o), log=progress, window=o.solve.window)
    people = []
    for s, r, k, info, msg in zip(seqs, res.people, kinds, kp_infos, shape_msgs):
        p = pose_sequence(body, r.sequence)
        people.append(
            PersonResult(
                sequence=r.sequence,
                input=s,
                cues=k,
                keypoints=info,
                refine=r,
                joints_world=p.joints.cpu().numpy(),
                coco17_world=p.coco17.cpu().numpy(),
                feet_world=p.feet.cpu().numpy(),
                shape_note=msg,
                track=r.sequence.meta.get("track"),
            )
        )
    for p in people:  # nothing non-finite is ever written (exit 2 instead)
        s = p.sequence
        check_finite_motion(
            _named(job),
            f"refined motion of track {p.track}",
            s,
            joints_world=p.joints_world,
            feet_world=p.feet_world,
        )

    def report() -> dict:
        rep = res.report()
        rep.update(
            input=str(job.input), cues=kinds, body=o.body.kind, keypoints=kp_infos, layout="htd-refine/people-v1"
        )
        return rep

    cam = res.camera
    camera = CameraFacts.from_info(res.camera_info, frames=int(cam.frames.size))
    out = RefineFileResult(
        people=people,
        camera=camera,
        scale=res.scale,
        wall_time_s=res.wall_time_s,
        all_tracks=True,
        notes=notes.lines,
        output=job.output,
        report_path=job.report,
        _report_builder=report,
    )
    _write_tracks(job, out, res, cam, people)
    for p in people:
        p.warning = warning_line(p.refine.guard, f"{job.input} track {p.track}")
    return out
