#!/usr/bin/env python3
"""Keypoint extraction speed (frames/s) on a 720×1280 video: decoding + BlazePose + COCO map.

Runs on the shared GVHMR demo video (``<data>/hmr_outputs/gvhmr_demo1/0_input_video.mp4``,
720×1280, 30 fps) or any ``--video``; no cache (a cached run is a file read). Modes:

* ``crop``: one person, BlazePose on crops around GVHMR's ``bbx_xys`` (what ``refine --video``
  does for GVHMR input);
* ``frame``: BlazePose's own person detection on the whole frame (tracking mode);
* ``decode``: decoding alone (``htd_refine.io.video``), for reference.

Prints wall-clock and CPU (process) time per frame. Usage:
python benchmarks/keypoints_speed.py [--video V] [--frames N] [--modes crop frame decode]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from htd_refine.data import data_dir
from htd_refine.detect.extract import PersonBoxes, extract_landmarks
from htd_refine.io.video import open_video


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    demo = data_dir() / "hmr_outputs" / "gvhmr_demo1"
    ap.add_argument("--video", default=str(demo / "0_input_video.mp4"))
    ap.add_argument("--frames", type=int, default=132)
    ap.add_argument("--modes", nargs="*", default=["decode", "crop", "frame"])
    args = ap.parse_args(argv)
    r = open_video(args.video)
    n = min(args.frames, r.num_frames)
    print(f"{args.video}: {r.size[0]}x{r.size[1]}, {r.fps:g} fps, {r.num_frames} frames; timing {n} frames")
    boxes = None
    if "crop" in args.modes:
        try:
            from htd_refine.io.probe import load_torch

            boxes = np.asarray(load_torch(demo / "preprocess_bbx.pt", "boxes")["bbx_xys"], np.float64)[:n]
        except Exception:
            w, h = r.size
            boxes = np.tile([w / 2, h / 2, max(w, h) * 0.9], (n, 1))
            print("no bbx_xys beside the video: a fixed centred box")
    for mode in args.modes:
        w0, c0 = time.perf_counter(), time.process_time()
        if mode == "decode":
            k = sum(1 for _ in r.frames(0, n))
            assert k == n
            det = n
        else:
            people = [PersonBoxes(0, boxes, "bbx_xys")] if mode == "crop" else None
            res = extract_landmarks(args.video, people, stop=n, progress=False, cache=False)
            det = int(res.detected.sum())
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        print(f"{mode:7s} {n / wall:7.1f} frames/s wall ({1000 * wall / n:6.1f} ms/frame), "
              f"CPU {1000 * cpu / n:6.1f} ms/frame, person found in {det}/{n} frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
