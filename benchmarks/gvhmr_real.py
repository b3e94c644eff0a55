"""Refine the real GVHMR demo outputs: raw ViTPose keypoints vs PVA-Net cues.

There is no ground truth for these videos, so this prints what can be measured: jitter of the
world joints (10 m/s³, GVHMR convention), 2D reprojection error against the ViTPose keypoints
with confidence > 0.5 (px), and foot-point speed while the predicted foot speed is below
ξ_v (a sliding proxy, mm/frame). Usage:

    python benchmarks/gvhmr_real.py [--data DIR] [--iters 1500] [--solver adam|lm] [--camera-smoothing auto|SIGMA]
        [--camera-refine auto|on|off] [--lock recursive|run] [--pva-model M] [--cue-gate camera|off|full-share|all]
        [--skip-kp] [--json OUT]

GVHMR saves no camera: the readers recover it from the world and in-camera roots
(``meta['camera'] = "from roots"``), so ``--camera-smoothing auto`` (the default) low-passes it.
"""
from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import project, world_to_camera
from htd_refine.cues.cues import cues_from_sequence
from htd_refine.cues.predict import predict_cues
from htd_refine.data import data_dir, gvhmr_demo_outputs
from htd_refine.io.atomic import save_json
from htd_refine.io.readers import read_input
from htd_refine.metrics import jitter
from htd_refine.optim import CameraConfig, RefineConfig, SolverConfig, refine
from htd_refine.optim.camera import parse_camera_smoothing, policy_camera
from htd_refine.optim.postproc import PostprocConfig


def measure(body, seq) -> dict:
    out = pose_sequence(body, seq)
    d = seq.torch(dtype=torch.float64)
    uv = project(world_to_camera(out.coco17.double(), d["R_w2c"], d["t_w2c"]), d["K"]).numpy()
    ok = seq.kp2d_conf > 0.5
    feet = out.feet.double().numpy()
    step = np.linalg.norm(np.diff(feet, axis=0), axis=-1)  # (T-1, 4) metres per frame
    slow = step * seq.fps < 0.1
    return {"jitter": jitter(out.joints.double().numpy(), fps=seq.fps),
            "reproj_px": float(np.linalg.norm(uv - seq.kp2d, axis=-1)[ok].mean()),
            "slow_feet_mm_per_frame": float(step[slow].mean() * 1000) if slow.any() else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(data_dir()))
    ap.add_argument("--iters", type=int, default=1500)
    ap.add_argument("--solver", default="adam", choices=("adam", "lm"))
    ap.add_argument("--camera-smoothing", default="auto", help="auto (default) or a sigma in frames (0 = off)")
    ap.add_argument("--camera-refine", default="auto", choices=("auto", "on", "off"),
                    help="joint camera refinement (auto: cameras recovered from roots, as GVHMR's)")
    ap.add_argument("--lock", default=None, choices=("recursive", "run"),
                    help="contact lock of the post-processing (default: PostprocConfig's)")
    ap.add_argument(
        "--shape",
        default="estimated",
        choices=("estimated", "mean"),
        help="body shape: estimated from the keypoints as `htd-refine refine` does (default; GVHMR's SMPL-X "
        "betas do not fit the open body), or the body's mean shape",
    )
    ap.add_argument("--pva-model", default=None, help="PVA-Net model file (default: the shipped one)")
    ap.add_argument("--cue-gate", default="camera",
                    choices=("off", "camera", "full-share", "adaptive", "consistent", "all"),
                    help="per-sequence gates on the PVA-Net cues (htd_refine.cues.gate; refine --cue-gate)")
    ap.add_argument("--skip-kp", action="store_true", help="only the PVA-Net row (not the keypoints-only one)")
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    demos = gvhmr_demo_outputs(args.data)
    if not demos:
        raise SystemExit(f"no GVHMR outputs under {args.data}/hmr_outputs")
    results = {}
    ppc = PostprocConfig() if args.lock is None else PostprocConfig(lock=args.lock)
    print(f"machine: {platform.machine()} {platform.processor() or ''}, torch {torch.__version__}, 1 thread, "
          f"solver {args.solver}, {args.iters} iterations, --camera-smoothing {args.camera_smoothing}, "
          f"--camera-refine {args.camera_refine}, lock {ppc.lock}")
    print(f"{'demo':<12}{'cues':<10}{'frames':>7}{'jitter':>9}{'reproj px':>11}{'slow feet mm/f':>16}{'time s':>8}")
    for path in demos:
        seq = read_input(path)
        body = SkeletonBody(seq.family)
        rows = {"init": (measure(body, seq), 0.0)}  # GVHMR's own motion on the mean-shape body
        if args.shape == "estimated":
            from htd_refine.optim.shape import shape_for_input

            seq, msg = shape_for_input(seq, body)
            print(f"{path.parent.name}: {msg}")
        # the camera refine will use (its policy), as `refine` passes it to a camera-aware PVA-Net
        pcam = policy_camera(seq, parse_camera_smoothing(args.camera_smoothing))
        rows_cues = [] if args.skip_kp else [("kp2d", cues_from_sequence(seq))]
        rows_cues.append(("pva", predict_cues(seq, args.pva_model, camera=pcam, gate=args.cue_gate)))
        if "gate" in rows_cues[-1][1].meta:
            print(f"{path.parent.name}: cue gate {rows_cues[-1][1].meta['gate']}")
        for name, cues in rows_cues:
            t0 = time.perf_counter()
            cam = CameraConfig(smoothing=parse_camera_smoothing(args.camera_smoothing), refine=args.camera_refine)
            res = refine(seq, body, cues, RefineConfig(solver=SolverConfig(iters=args.iters, method=args.solver),
                                                       progress=False, camera=cam, postproc_config=ppc))
            rows[name] = (measure(body, res.sequence), time.perf_counter() - t0)
            cam = res.camera
        name = path.parent.name
        print(
            f"{name}: camera {cam['camera_source']}, smoothing sigma {cam['camera_smoothing_sigma_frames']:g} frames, "
            f"refined {cam.get('camera_refined', False)}"
            + (
                f" (correction rms {cam['camera_correction_rms_mm']:.1f} mm)"
                if "camera_correction_rms_mm" in cam
                else ""
            )
        )
        results[name] = {k: {**m, "seconds": s} for k, (m, s) in rows.items()}
        results[name]["camera"] = cam
        for k, (m, s) in rows.items():
            print(f"{name:<12}{k:<10}{seq.num_frames:>7}{m['jitter']:>9.2f}{m['reproj_px']:>11.2f}"
                  f"{m['slow_feet_mm_per_frame']:>16.2f}{s:>8.1f}")
    if args.json:
        save_json(args.json, results)


if __name__ == "__main__":
    main()
