#!/usr/bin/env python3
"""Fit the BlazePose → COCO-17 (as ViTPose-H places it) map on the shared GVHMR demo videos.

For each demo folder (``hmr4d_results.pt`` + ``0_input_video.mp4`` + ``preprocess_vitpose.pt``
+ ``preprocess_bbx.pt``): BlazePose landmarks on crops around GVHMR's ``bbx_xys`` (cached
beside the video or in ``~/.cache/htd_refine/keypoints``), then

* held-out evaluation: fit on one video, evaluate on the other (and the other way round);
  PCK@5/10/20 px per joint of the plain same-name map, of an offset-only map and of the full
  map, counted where ViTPose's confidence > 0.5 and BlazePose found the person;
* the shipped map: fitted on all videos, written to ``src/htd_refine/detect/coco_map.json``
  (``--write``).

Usage: python scripts/fit_coco_map.py [--data DIR] [--write] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from htd_refine.conventions import COCO17_NAMES
from htd_refine.data import data_dir
from htd_refine.detect.coco_map import CocoMap, fit_coco_map
from htd_refine.detect.extract import PersonBoxes, extract_landmarks
from htd_refine.io.probe import load_torch

MIN_VITPOSE_CONF = 0.5
THRESHOLDS = (5, 10, 20)


def load_demo(folder: Path):
    kp = np.asarray(load_torch(folder / "preprocess_vitpose.pt", "ViTPose keypoints"), np.float64)
    bx = load_torch(folder / "preprocess_bbx.pt", "boxes")
    xys = np.asarray(bx["bbx_xys"], np.float64)
    res = extract_landmarks(folder / "0_input_video.mp4", [PersonBoxes(0, xys, "bbx_xys")], stop=kp.shape[0],
                            log=lambda s: print(s, file=sys.stderr))
    L, det = res.landmarks[0].astype(np.float64), res.detected[0]
    valid = (kp[..., 2] > MIN_VITPOSE_CONF) & det[:, None]
    height = np.median(xys[:, 2] / 1.2)
    return dict(name=folder.name, L=L, det=det, vit=kp[..., :2], valid=valid, height=height, frames=kp.shape[0])


def pck_table(pred, gt, valid) -> np.ndarray:
    """(len(THRESHOLDS)+1, 18): PCK per joint and overall, plus the median error (last row)."""
    e = np.linalg.norm(pred - gt, axis=-1)
    rows = []
    for th in THRESHOLDS:
        per = [100.0 * float((e[:, j][valid[:, j]] <= th).mean()) for j in range(17)]
        rows.append(per + [100.0 * float((e[valid] <= th).mean())])
    rows.append([float(np.median(e[:, j][valid[:, j]])) for j in range(17)] + [float(np.median(e[valid]))])
    return np.array(rows)


def scaled_pck(pred, gt, valid, height_px: float, th_at_400: float = 10.0) -> float:
    """PCK at ``th_at_400`` px for a 400-px-tall person: the threshold scaled by height / 400."""
    e = np.linalg.norm(pred - gt, axis=-1)
    return 100.0 * float((e[valid] <= th_at_400 * height_px / 400.0).mean())


def offset_only(train) -> CocoMap:
    m = fit_coco_map(train["L"], train["vit"], train["valid"].astype(float), ridge=1e9)  # weights shrunk to 0
    # refit the offsets alone (ridge above also shrinks them): mean residual in scale units
    from htd_refine.detect.coco_map import BASE, landmark_scale

    s = landmark_scale(train["L"])
    off = np.zeros((17, 2))
    for j, b in enumerate(BASE):
        ok = train["valid"][:, j]
        off[j] = np.median((train["vit"][ok, j] - train["L"][ok, b, :2]) / s[ok, None], axis=0)
    m.offsets = off
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="folder holding gvhmr_demo*/ (default: <data>/hmr_outputs)")
    ap.add_argument("--write", action="store_true", help="write the map fitted on all videos into the package")
    ap.add_argument("--json", default=None, help="write the evaluation tables here")
    args = ap.parse_args(argv)
    root = Path(args.data) if args.data else data_dir() / "hmr_outputs"
    demos = [load_demo(f) for f in sorted(root.glob("gvhmr_demo*")) if (f / "0_input_video.mp4").exists()]
    if len(demos) < 2:
        print(f"need two GVHMR demo folders with video under {root}", file=sys.stderr)
        return 2
    ident = CocoMap.identity()
    report = {"thresholds_px": THRESHOLDS, "min_vitpose_conf": MIN_VITPOSE_CONF, "videos": {}}
    names = list(COCO17_NAMES) + ["all"]
    for test in demos:
        train = [d for d in demos if d is not test]
        cat = {k: np.concatenate([d[k] for d in train]) for k in ("L", "vit", "valid")}
        full = fit_coco_map(cat["L"], cat["vit"], cat["valid"].astype(float))
        off = offset_only(cat)
        out = {}
        from htd_refine.detect.keypoints import smooth_landmarks

        Ls = smooth_landmarks(test["L"][None], test["det"][None], 30.0)[0]
        for label, m, L in (
            ("same-name", ident, test["L"]),
            ("offset only", off, test["L"]),
            ("calibrated map", full, test["L"]),
            ("map + 1-frame smoothing", full, Ls),
        ):
            pred, _ = m.apply(L, test["det"])
            out[label] = pck_table(pred, test["vit"], test["valid"]).tolist()
            out[label + " @10px-at-400px"] = scaled_pck(pred, test["vit"], test["valid"], test["height"])
        report["videos"][test["name"]] = {"fitted_on": [d["name"] for d in train], "frames": test["frames"],
                                          "detected_frames": int(test["det"].sum()),
                                          "person_height_px": float(test["height"]), "tables": out}
        print(f"\n== {test['name']} (held out; map fitted on {', '.join(d['name'] for d in train)}); "
              f"{int(test['det'].sum())}/{test['frames']} frames detected; person ≈ {test['height']:.0f} px tall")
        tabs = {k: v for k, v in out.items() if not k.endswith("400px")}
        print(f"{'joint':16s}" + "".join(f"{lab[:14]:>26s}" for lab in tabs))
        print(f"{'':16s}" + "".join(f"{'@5 @10 @20  med px':>26s}" for _ in tabs))
        for j, n in enumerate(names):
            print(
                f"{n:16s}"
                + "".join("{:>8.1f}{:>6.1f}{:>6.1f}{:>6.1f}".format(*np.array(t)[:, j]) for t in tabs.values())
            )
        th = 10.0 * test["height"] / 400.0
        print(f"PCK at 10 px scaled to a 400-px person (= {th:.1f} px here): " +
              ", ".join(f"{k[:-15]} {v:.1f} %" for k, v in out.items() if k.endswith("400px")))
    if args.write:
        cat = {k: np.concatenate([d[k] for d in demos]) for k in ("L", "vit", "valid")}
        m = fit_coco_map(cat["L"], cat["vit"], cat["valid"].astype(float), version="gvhmr-demos-vitpose-h-v1")
        m.info = {"fitted_on": [d["name"] for d in demos], "frames": int(sum(d["frames"] for d in demos)),
                  "target": "ViTPose-H COCO-17 (GVHMR preprocess_vitpose.pt)",
                  "script": "scripts/fit_coco_map.py"}
        dest = Path(__file__).resolve().parents[1] / "src" / "htd_refine" / "detect" / "coco_map.json"
        m.save(dest)
        print(f"\nwrote {dest}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
