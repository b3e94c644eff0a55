"""``htd-refine demo``: the main job end to end on a built-in example.

A walk made by the open body is the ground truth; a hand-held virtual camera films it; a
TRAM-like error model corrupts it into an HMR-style initialization; simulated PVA-Net-like
cues (noisy 2D keypoints, camera-space velocities and accelerations) drive HTD-Refine. No
licensed files and no datasets are needed.
"""
from __future__ import annotations

from pathlib import Path

from .refine import add_runtime_arguments, apply_runtime


def add_arguments(p) -> None:
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--frames", type=int, default=240, help="length of the example in frames at 30 fps")
    p.add_argument("--solver", default="lm", choices=("adam", "lm"),
                   help="lm (default): converged Gauss-Newton/LM; adam: the paper's 1,500-step schedule")
    p.add_argument("--iters", type=int, default=1500, help="Adam iterations with --solver adam (paper: 1500)")
    p.add_argument(
        "--init", default="tram", choices=("tram", "gvhmr", "human3r"), help="which HMR error model to simulate"
    )
    p.add_argument("--scene", default="moving", choices=("moving", "static"), help="camera: hand-held or tripod")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--no-render", action="store_true", help="skip demo.mp4 and view.html (the video render and the browser viewer)"
    )
    p.add_argument(
        "--render-height", type=int, default=720, help="height of the rendered video's panels in pixels (default 720)"
    )
    add_runtime_arguments(p)


def metrics_inputs(body, seq) -> dict:
    """What :func:`htd_refine.metrics.compute_motion_metrics` needs from a MotionSequence."""
    from ..body import pose_sequence

    out = pose_sequence(body, seq)
    return dict(
        joints_world=out.joints.cpu().double().numpy(),
        feet_world=out.feet.cpu().double().numpy(),
        R_w2c=seq.R_w2c.astype(float),
        t_w2c=seq.t_w2c.astype(float),
    )


def format_table(rows: dict) -> str:
    from ..metrics import METRIC_KEYS, METRIC_UNITS

    head = f"{'':<16}" + "".join(f"{k.upper():>11}" for k in METRIC_KEYS)
    units = f"{'':<16}" + "".join(f"{'(' + METRIC_UNITS[k] + ')':>11}" for k in METRIC_KEYS)
    lines = [head, units]
    for name, m in rows.items():
        lines.append(f"{name:<16}" + "".join(f"{m[k]:>11.2f}" for k in METRIC_KEYS))
    return "\n".join(lines)


def _write_outputs(out_dir: Path, cpu_body, scene, gt_seq, gt_m, init, result, cues, rows: dict, fps: float) -> None:
    """refined.npz, init.npz, gt.npz, cues.npz, metrics.json and dynamics.png of the demo."""
    import torch

    from ..body import pose_sequence
    from ..conventions import SMPL_JOINT_NAMES, world_to_camera
    from ..cues.cues import save_cues_npz
    from ..io.atomic import save_json
    from ..io.npz import save_sequence_npz
    from ..viz import plot_dynamics

    refined_out = pose_sequence(cpu_body, result.sequence)
    save_sequence_npz(
        out_dir / "refined.npz",
        result.sequence,
        joints_world=refined_out.joints.numpy(),
        coco17_world=refined_out.coco17.numpy(),
        feet_world=refined_out.feet.numpy(),
    )
    save_sequence_npz(out_dir / "init.npz", init, joints_world=metrics_inputs(cpu_body, init)["joints_world"])
    save_sequence_npz(out_dir / "gt.npz", gt_seq, joints_world=gt_m["joints_world"], feet_world=gt_m["feet_world"])
    save_cues_npz(out_dir / "cues.npz", cues)
    save_json(out_dir / "metrics.json", {"metrics": rows, "refine": result.report()})

    def cam(seq_m):  # speeds are compared in the true camera frame, as the cues are
        j = torch.as_tensor(seq_m["joints_world"])
        return world_to_camera(
            j, torch.as_tensor(scene.R_w2c, dtype=j.dtype), torch.as_tensor(scene.t_w2c, dtype=j.dtype)
        ).numpy()

    joints = [SMPL_JOINT_NAMES.index(n) for n in ("left_ankle", "right_wrist")]
    plot = plot_dynamics(
        out_dir / "dynamics.png",
        {
            "GT": cam(gt_m),
            "init": cam(metrics_inputs(cpu_body, init)),
            "refined": cam(metrics_inputs(cpu_body, result.sequence)),
        },
        fps,
        joints,
        [SMPL_JOINT_NAMES[j] for j in joints],
        title="HTD-Refine demo (camera frame)",
    )
    print(f"wrote {out_dir}/refined.npz, init.npz, gt.npz, cues.npz, metrics.json and {plot}")


def run(args) -> int:
    import numpy as np
    import torch

    from ..bench.cues_sim import simulate_cues
    from ..bench.retarget import gt_from_params, synthetic_walk_params
    from ..bench.scenes import make_scene
    from ..bench.simulate import MODELS, simulate
    from ..body import SkeletonBody
    from ..metrics import compute_motion_metrics
    from ..optim import RefineConfig, SolverConfig, refine

    apply_runtime(args)
    out_dir = Path(args.out)
    fps = 30.0
    rng = np.random.default_rng(args.seed)
    body = SkeletonBody("smplx").to(args.device)
    cpu_body = SkeletonBody("smplx")
    gt = gt_from_params(cpu_body, *synthetic_walk_params(args.frames, fps, rng), fps=fps, name="demo-walk")
    scene = make_scene(args.scene, gt.joints[:, 0], gt.coco17, fps, rng)
    gt_seq = gt.to_sequence(scene.R_w2c, scene.t_w2c, scene.K, scene.image_size)
    init = simulate(gt, scene, MODELS[args.init](), rng, body=cpu_body)
    cues, _ = simulate_cues(gt, scene, rng)
    init = init.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf)

    print(
        f"demo: {args.frames} frames of a walk, {args.scene} camera, {args.init}-like initialization, "
        f"simulated cues; refining with "
        + (f"{args.iters} Adam iterations" if args.solver == "adam" else "the converged LM solver")
        + f" on {args.device}"
    )
    result = refine(
        init,
        body,
        cues,
        RefineConfig(
            solver=SolverConfig(method=args.solver, iters=args.iters),
            device=torch.device(args.device),
            progress=not args.quiet,
        ),
    )

    gt_m = metrics_inputs(cpu_body, gt_seq)
    rows = {
        "init": compute_motion_metrics(metrics_inputs(cpu_body, init), gt_m, fps=fps),
        "HTD-Refine": compute_motion_metrics(metrics_inputs(cpu_body, result.sequence), gt_m, fps=fps),
    }
    print(format_table(rows))

    _write_outputs(out_dir, cpu_body, scene, gt_seq, gt_m, init, result, cues, rows, fps)
    if not args.no_render:
        write_visuals(out_dir, gt_seq, init, result.sequence, args)
    return 0


def write_visuals(out_dir: Path, gt_seq, init, refined, args) -> None:
    """demo.mp4 (in-camera overlay on a neutral background + world view) and view.html (browser viewer)."""
    from ..viz.html import write_viewer
    from ..viz.render import RenderOptions, render_video
    from ..viz.scene import motion_from_sequence

    label = f"{args.init.upper() if args.init != 'human3r' else 'Human3R'}-like init"
    m_init = motion_from_sequence(init, "init", label=label)
    m_ref = motion_from_sequence(refined, "refined", label="HTD-Refine")
    m_gt = motion_from_sequence(gt_seq, "gt", label="ground truth")
    h = m_ref.image_size[1]
    scale = min(1.0, args.render_height / h) if args.render_height > 0 else 1.0
    stats = render_video(
        out_dir / "demo.mp4",
        [m_init, m_ref],
        # the skinned body (z-buffered in NumPy: ~2.5x the capsules' world-view drawing, docs/export.md)
        options=RenderOptions(scale=scale, progress=not args.quiet, joint="left_ankle", body="mesh"),
    )
    write_viewer(out_dir / "view.html", [m_gt, m_init, m_ref], title="htd-refine demo", joint="left_ankle")
    print(f"wrote {out_dir}/demo.mp4 ({stats.summary()}) and {out_dir}/view.html")
