"""``htd-refine refine INPUT --track all -o OUT.npz``: every track of an input refined together in one world.

One shared camera, one camera policy, one scale pooled over the people, each person's own
energy (:mod:`htd_refine.optim.multi`); one output holding all people with the shared camera
(layout: :mod:`htd_refine.io.people`; read it back with
:func:`htd_refine.io.people.load_people`).
"""
from __future__ import annotations

import sys


def run_all_tracks(args, summary: "dict | None" = None) -> int:
    import numpy as np

    from ..body import pose_sequence
    from ..io.atomic import atomic_group, save_json
    from ..io.people import save_people_npz
    from ..io.readers import read_all_tracks
    from ..optim.multi import refine_people
    from .keypoints import describe, video_keypoints
    from .refine import apply_runtime, config_from_args, make_body_from_args, resolve_cues

    if getattr(args, "stream", False):
        from ..core.errors import InputError

        raise InputError(f"{args.input}: --stream refines one track; with --track all pass a --track id, or drop --stream")
    apply_runtime(args)
    seqs = read_all_tracks(args.input, format=args.format, fps=args.fps,
                           image_size=tuple(args.orig_size) if args.orig_size else None, long_gaps=args.long_gaps)
    body = make_body_from_args(args, seqs[0].family)
    log = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    if getattr(args, "camera", None):
        from ..io.camera_file import load_camera_file, rebase_on_camera
        from ..body.betas import rest_pelvis

        cam = load_camera_file(args.camera)
        seqs = [rebase_on_camera(s, cam, rest_pelvis(body, s.betas)) for s in seqs]
    seqs, kp_infos = video_keypoints(seqs, args, body)
    from ..optim.shape import shape_for_input

    shaped = [shape_for_input(s, body) for s in seqs]  # each person's own shape where the input's betas do not fit
    seqs = [s for s, _ in shaped]
    for s, (_, msg) in zip(seqs, shaped):
        if msg:
            print(f"  track {s.meta.get('track')}: {msg}")
    resolved = [resolve_cues(args.cues, s, args, body) for s in seqs]
    cues, kinds = [c for c, _ in resolved], [k for _, k in resolved]
    log(f"{len(seqs)} people: tracks {[s.meta.get('track') for s in seqs]}")
    res = refine_people(seqs, body, cues, config_from_args(args), log=log, window=getattr(args, "window", "auto"))
    outs = [r.sequence for r in res.people]
    extras = []
    for s in outs:
        o = pose_sequence(body, s)
        extras.append({"joints_world": o.joints.cpu().numpy(), "coco17_world": o.coco17.cpu().numpy(),
                       "feet_world": o.feet.cpu().numpy()})
    cam = res.camera
    from ..io.validate import check_finite_output

    for s, ex in zip(outs, extras):  # nothing non-finite is ever written (exit 2 instead)
        check_finite_output(args.out, f"refined motion of track {s.meta.get('track')}", global_orient=s.global_orient,
                            body_pose=s.body_pose, transl=s.transl, R_w2c=s.R_w2c, t_w2c=s.t_w2c, K=s.K,
                            joints_world=ex["joints_world"], feet_world=ex["feet_world"])
    rep = res.report()
    rep.update(input=str(args.input), cues=kinds, body=args.body, keypoints=kp_infos, layout="htd-refine/people-v1")
    with atomic_group():  # -o and --report together, or neither (a full disk)
        save_people_npz(args.out, outs, cam.frames, cam.R_w2c, cam.t_w2c, cam.K, extras,
                        camera_source=np.str_(res.camera_info.get("camera_source", "")),
                        camera_smoothing_sigma_frames=np.float64(res.camera_info.get("camera_smoothing_sigma_frames", 0.0)),
                        guard_status=np.array([r.guard.get("status", "off") for r in res.people]))
        if args.report:
            save_json(args.report, rep)
    print(f"wrote {args.out} ({len(outs)} people, {cam.frames.size} camera frames, one shared camera, "
          f"scale {res.scale:.4f}, {res.wall_time_s:.1f} s)")
    from ..optim.guard import warning_line

    for s, k, info, r in zip(outs, kinds, kp_infos, res.people):
        print(f"  track {s.meta.get('track')}: {s.num_frames} frames, cues: {k}; {describe(info)}")
        warn = warning_line(r.guard, f"{args.input} track {s.meta.get('track')}")
        if warn:
            print(warn, file=sys.stderr)
    if args.report:
        print(f"wrote {args.report}")
    if summary is not None:
        summary.update(report=rep, cues=",".join(kinds), frames=int(sum(s.num_frames for s in outs)), keypoints=kp_infos,
                       people=len(outs), status=",".join(r.guard.get("status", "off") for r in res.people))
    return 0
