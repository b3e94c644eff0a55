#!/usr/bin/env python3
"""Refining the shared GVHMR demos with keypoints detected in their videos instead of ViTPose.

For each demo: ``refine`` three ways through the CLI (``htd-refine refine``), all with
``--cues auto`` (PVA-Net on whatever keypoints the sequence carries):

* ``vitpose``: GVHMR's own ``preprocess_vitpose.pt`` (the reference);
* ``video``: ``--video auto --keypoints-from video`` (BlazePose on crops around ``bbx_xys``,
  calibrated COCO map), ViTPose ignored;
* ``tram`` (and ``tram_s3`` with ``--camera-smoothing 3``, the policy GVHMR's camera gets): a TRAM-format copy of the
demo (``camera.npy`` + ``hps/hps_track_0.npy``, no
  keypoints) refined with ``--video`` (its boxes come from the projected motion).

Prints, against the ViTPose-H keypoints (conf > 0.5): mean reprojection error (px) of the
init and of each refinement, and the world-joint jitter (m/s³) of each.

Usage: python benchmarks/video_keypoints_real.py [--iters 1500] [--demos gvhmr_demo1 ...]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import project, world_to_camera
from htd_refine.data import data_dir
from htd_refine.io.npz import load_sequence_npz
from htd_refine.io.readers import read_input
from htd_refine.metrics import jitter


def reproj_px(body, seq, kp, conf, min_conf=0.5) -> float:
    d = seq.torch(dtype=torch.float64)
    out = pose_sequence(body, seq)
    uv = project(world_to_camera(out.coco17.double(), d["R_w2c"], d["t_w2c"]), d["K"]).numpy()
    ok = conf > min_conf
    return float(np.linalg.norm(uv - kp, axis=-1)[ok].mean())


def jit(body, seq) -> float:
    return float(jitter(pose_sequence(body, seq).joints.double().numpy(), fps=seq.fps))


def write_tram(seq, folder: Path) -> Path:
    """A TRAM-format copy of a sequence: camera.npy (camera-to-world, world_cam_R/T) + hps/hps_track_0.npy
    (camera frame)."""
    from scipy.spatial.transform import Rotation

    from htd_refine.body.betas import rest_pelvis

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "hps").mkdir(exist_ok=True)
    R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
    Rc2w = np.transpose(R, (0, 2, 1))
    tc2w = -np.einsum("tij,tj->ti", Rc2w, t)
    K = np.asarray(seq.K[0], np.float64)
    np.save(folder / "camera.npy", {"world_cam_R": Rc2w, "world_cam_T": tc2w, "img_focal": float(K[0, 0]),
                                    "img_center": np.array([K[0, 2], K[1, 2]])}, allow_pickle=True)
    body = SkeletonBody("smpl")
    J0 = rest_pelvis(body, None)
    Rw = Rotation.from_rotvec(np.asarray(seq.global_orient, np.float64)).as_matrix()
    Rcam = R @ Rw
    # camera-frame translation: pelvis_c = R (transl_w + J0) + t = transl_c + J0
    tr_c = np.einsum("tij,tj->ti", R, np.asarray(seq.transl, np.float64) + J0) + t - J0
    T = seq.num_frames
    bp = np.asarray(seq.body_pose, np.float64).reshape(T, -1, 3)
    rot = np.zeros((T, 24, 3, 3))
    rot[:, 0] = Rcam
    rot[:, 1:1 + bp.shape[1]] = Rotation.from_rotvec(bp.reshape(-1, 3)).as_matrix().reshape(T, -1, 3, 3)
    rot[:, 1 + bp.shape[1]:] = np.eye(3)
    np.save(
        folder / "hps" / "hps_track_0.npy",
        {
            "pred_rotmat": rot.astype(np.float32),
            "pred_shape": np.zeros((T, 10), np.float32),
            "pred_trans": tr_c[:, None].astype(np.float32),
            "frame": np.arange(T),
        },
        allow_pickle=True,
    )
    return folder


def refine_cli(inp, out, iters, extra=()) -> tuple[dict, float, str]:
    rep = Path(str(out) + ".json")
    cmd = [sys.executable, "-m", "htd_refine", "refine", str(inp), "-o", str(out), "--iters", str(iters), "--quiet",
           "--report", str(rep), *extra]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    return json.loads(rep.read_text()), time.perf_counter() - t0, p.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=1500)
    ap.add_argument("--demos", nargs="*", default=["gvhmr_demo1", "gvhmr_demo2"])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    results = {}
    tmp = Path(tempfile.mkdtemp(prefix="htd_vk_"))
    for name in args.demos:
        folder = data_dir() / "hmr_outputs" / name
        seq = read_input(folder)
        body = SkeletonBody(seq.family)
        kp, conf = seq.kp2d, seq.kp2d_conf
        row = {
            "frames": seq.num_frames,
            "init": {"reproj_px": reproj_px(body, seq, kp, conf), "jitter": jit(body, seq)},
        }
        runs = {
            "vitpose": (folder, ()),
            "video": (folder, ("--video", "auto", "--keypoints-from", "video")),
            "tram": (write_tram(seq, tmp / f"{name}_tram"), ("--video", str(folder / "0_input_video.mp4"))),
            # TRAM's camera counts as given, so `auto` leaves it unsmoothed; this one is GVHMR's
            # root-recovered camera, which `auto` smooths in the two runs above: same policy here.
            "tram_s3": (
                tmp / f"{name}_tram",
                ("--video", str(folder / "0_input_video.mp4"), "--camera-smoothing", "3"),
            ),
        }
        for label, (inp, extra) in runs.items():
            rep, wall, stdout = refine_cli(inp, tmp / f"{name}_{label}.npz", args.iters, extra)
            out = load_sequence_npz(tmp / f"{name}_{label}.npz")
            b = SkeletonBody(out.family)
            row[label] = {"reproj_px": reproj_px(b, out, kp, conf), "jitter": jit(b, out), "cues": rep["cues"],
                          "keypoints": rep.get("keypoints", {}).get("keypoints"), "wall_s": wall,
                          "stdout": [s for s in stdout.splitlines() if s.startswith(("keypoints", "wrote", "camera"))]}
        results[name] = row
        print(f"\n== {name} ({seq.num_frames} frames, {args.iters} iterations)")
        print(f"{'':10s} {'cues':6s} {'keypoints':10s} {'reproj vs ViTPose px':>22s} {'jitter m/s^3':>14s}")
        for label in ("init", "vitpose", "video", "tram", "tram_s3"):
            r = row[label]
            print(f"{label:10s} {r.get('cues', '-'):6s} {str(r.get('keypoints', '-')):10s} {r['reproj_px']:22.2f} "
                  f"{r['jitter']:14.1f}")
        print(
            "video jitter / ViTPose-driven jitter: "
            f"{row['video']['jitter'] / row['vitpose']['jitter']:.3f}; tram-format: "
            f"{row['tram']['jitter'] / row['vitpose']['jitter']:.3f}"
            f" (camera smoothed as GVHMR's: {row['tram_s3']['jitter'] / row['vitpose']['jitter']:.3f})"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
