#!/usr/bin/env python3
"""PCK of the video keypoints on a 400-px-tall person: GVHMR demo 1 downscaled (video, boxes and ViTPose-H alike).

The COCO map is fitted on demo 2 only (held out). The downscaled video is written once under
/tmp/htd_keypoints_400px/ (H.264, crf 16). Usage: python benchmarks/keypoints_400px.py
"""
import contextlib
import io
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from htd_refine.data import data_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'scripts'))
import fit_coco_map as F

from htd_refine.detect.coco_map import CocoMap, fit_coco_map
from htd_refine.detect.extract import PersonBoxes, extract_landmarks
from htd_refine.detect.keypoints import smooth_landmarks
from htd_refine.io.probe import load_torch
from htd_refine.io.video import VideoWriter, open_video

root = data_dir() / 'hmr_outputs'
with contextlib.redirect_stderr(io.StringIO()):
    d2 = F.load_demo(root / 'gvhmr_demo2')
m = fit_coco_map(d2['L'], d2['vit'], d2['valid'].astype(float))
d1 = root / 'gvhmr_demo1'
kp = np.asarray(load_torch(d1 / 'preprocess_vitpose.pt', 'v'), np.float64)
xys = np.asarray(load_torch(d1 / 'preprocess_bbx.pt', 'b')['bbx_xys'], np.float64)
h = np.median(xys[:, 2] / 1.2)
f = 400.0 / h
r = open_video(d1 / '0_input_video.mp4')
W, H = int(round(r.size[0] * f)) // 2 * 2, int(round(r.size[1] * f)) // 2 * 2
out = Path(tempfile.gettempdir()) / 'htd_keypoints_400px' / 'demo1_400px.mp4'
out.parent.mkdir(exist_ok=True)
if not out.exists():
    with VideoWriter(out, fps=r.fps, size=(W, H), crf=16) as w:
        for img in r.frames():
            w.write(cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA))
res = extract_landmarks(out, [PersonBoxes(0, xys * f, 'scaled bbx_xys')], progress=False, cache=True)
L = res.landmarks[0]
det = res.detected[0]
vit = kp[..., :2] * f
valid = (kp[..., 2] > 0.5) & det[:, None]
for name, mm, LL in (('same-name', CocoMap.identity(), L), ('map (fit on demo2)', m, L),
                     ('map + smoothing', m, smooth_landmarks(L[None], det[None], 30.0)[0])):
    p, _ = mm.apply(LL, det)
    t = F.pck_table(p, vit, valid)
    print(f'{name:22s} person {h*f:.0f} px tall ({W}x{H}): PCK@5/10/20 = {t[0,-1]:.1f} / {t[1,-1]:.1f} / {t[2,-1]:.1f} '
          f'%, median {t[3,-1]:.1f} px; detected {det.sum()}/{det.size}')
