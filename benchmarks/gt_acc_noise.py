"""How much of a retargeted clip's acceleration is the IK's own jitter, and how much is motion?

PVA-Net's acceleration targets are second differences of retargeted motion capture. A per-frame
IK that is not converged, or weakly tied in time, adds frame-to-frame jitter that the source
markers do not have; a second difference multiplies it by fps² (×900 at 30 fps), so a few mm
become m/s². Printed per IK setting, on CMU 131 (the PVA-Net validation clips):

* ``fit``: IK residual at the matched joints, mm (mean);
* ``gt`` / ``src``: RMS acceleration (m/s², per joint vector) of the retargeted joints and of
  the source joints they are fitted to (same frames, 30 fps, source scaled by the fit's scale);
* ``added``: RMS of the difference — acceleration that is the IK's, not the motion's.

Then the *ceiling* of any predictor that only sees slowly varying evidence: the exact
retargeted COCO-17 joints (the evaluation's targets) low-passed with a Gaussian of σ frames,
as a percentage of the targets' own spread (the mean predictor's RMSE). Usage:

    python benchmarks/gt_acc_noise.py [--mocap DIR] [--clips N]
"""
from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from htd_refine.bench.retarget import CORRESPONDENCE, RetargetConfig, retarget_clip
from htd_refine.mocap import load_clip, resample_clip

SETTINGS = ((120, 1e-3), (400, 1e-3), (120, 1e-2), (200, 1e-2), (400, 1e-2))


def acc(j: np.ndarray, fps: float) -> np.ndarray:
    return (j[2:] - 2 * j[1:-1] + j[:-2]) * fps**2


def rms(x: np.ndarray) -> float:
    return float(np.sqrt((x**2).sum(-1).mean()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mocap", default="../shared/data/mocap")
    ap.add_argument("--clips", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    files = sorted((Path(args.mocap) / "cmu_131_bvh").glob("*.bvh"))[: args.clips]
    if not files:
        raise SystemExit(f"no CMU 131 BVH files under {args.mocap}")
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} thread, torch {torch.__version__}")
    for f in files:
        clip = resample_clip(load_clip(f), 30.0)
        tab = CORRESPONDENCE[clip.skeleton]
        smpl = sorted(tab)
        ci = [clip.joint_names.index(tab[j][0]) for j in smpl]
        print(f"\n{f.name} ({clip.positions.shape[0]} frames at 30 fps)")
        print(f"  {'IK iters, w_smooth':<20}{'fit mm':>8}{'gt':>8}{'src':>8}{'added':>8}{'s':>7}")
        best = None
        for iters, ws in SETTINGS:
            t = time.perf_counter()
            g = retarget_clip(clip, cfg=RetargetConfig(iters=iters, root_iters=max(1, iters // 6), w_smooth=ws))
            a_s, a_g = acc(clip.positions[:, ci] * g.scale, 30.0), acc(g.joints[:, smpl], 30.0)
            print(f"  {f'{iters}, {ws:g}':<20}{g.fit_error_mm_mean:>8.1f}{rms(a_g):>8.2f}{rms(a_s):>8.2f}"
                  f"{rms(a_g - a_s):>8.2f}{time.perf_counter() - t:>7.1f}")
            if (iters, ws) == (200, 1e-2):
                best = g
        assert best is not None
        j = best.coco17.astype(np.float64)
        a = acc(j, best.fps)
        spread = float(np.sqrt(((a - a.mean((0,), keepdims=True)) ** 2).mean()))
        line = []
        for s in (0.5, 1.0, 1.5, 2.0):
            e = acc(gaussian_filter1d(j, s, axis=0, mode="nearest"), best.fps) - a
            line.append(f"σ={s:g}: {np.sqrt((e[2:-2] ** 2).mean()) / spread * 100:.0f} %")
        print(f"  ceiling (IK 200, 1e-2; per-component spread {spread:.2f} m/s²): exact targets low-passed, "
              "RMSE / spread: " + ", ".join(line))


if __name__ == "__main__":
    main()
