"""The turning-point pops (issue 21, round 5): what the refined foot does where the GT's foot point dips below
0.1 m/s for fewer than ``--brief`` frames (a swinging foot's turning point, a toe's roll), and whether the
keypoints could show that dip.

For the "brief" pops of :mod:`feet_pops_split` (refined point > 0.2 m/s on a GT-still frame in a still run shorter
than ``--brief`` frames), medians over those foot-frames of the dev pool (``feet_contacts_diag.dev_cases``):

* ``v_gt``, ``v_init``, ``v_ref`` (m/s) at the pop frame, and ``v_gt~`` the GT's speed after a Gaussian low-pass of
  its positions (σ ``--sigma`` frames): a dip a smooth motion of that time scale still shows, or not;
* ``around``: the refined speed ±3 frames away (mean); ``dip`` = 1 − v_ref / around (0: no dip at all, the refined
  foot passes the turning point at its swing speed; the GT's own ``dip_gt`` beside it);
* ``acc_ref / acc_gt``: the refined point's acceleration (m/s²) there over the GT's (< 1: too smooth; > 1: jitter);
* ``ankle``: share of those pops whose GT ankle (same side) is also slower than 0.1 m/s (else a toe / heel roll
  about a moving ankle, which the ankle keypoint cannot show);
* exact cameras only: ``snr`` = the GT ankle's image-speed dip (px/frame, the ±3-frame mean minus the dip frame's)
  over the keypoints' frame-to-frame noise (the rms of the ankle keypoint's per-frame motion minus the GT
  projection's, px/frame): below ≈ 1 a dip of that length is not recoverable from the keypoints.

    python benchmarks/feet_turning.py [--clips 0,1] [--keys moving/exact,static/exact] [--seed 0]
        [--settings off,on] [--brief 6] [--sigma 1.5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402
from feet_contacts_diag import dev_case_arguments, dev_cases, speeds  # noqa: E402
from feet_pops_split import refine_capture, run_masks  # noqa: E402

from htd_refine.bench.methods import fk  # noqa: E402
from htd_refine.conventions import project, world_to_camera  # noqa: E402

COLS = ("n", "v_gt", "v_gt~", "v_init", "v_ref", "dip", "dip_gt", "acc_ratio", "ankle", "snr")
ANKLE = (15, 15, 16, 16)  # COCO ankle of each foot point (left toe, left heel, right toe, right heel)


def _gauss(x: np.ndarray, sigma: float) -> np.ndarray:
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = np.concatenate((np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)), 0)
    return sum(w * pad[i:i + x.shape[0]] for i, w in enumerate(k))


def _acc(f: np.ndarray, fps: float) -> np.ndarray:
    a = np.zeros(f.shape[:2])
    a[1:-1] = np.linalg.norm(f[2:] - 2 * f[1:-1] + f[:-2], axis=-1) * fps * fps
    return a


def _around(v: np.ndarray, t: int, n: int) -> float:
    idx = [u for u in (t - 3, t + 3) if 0 <= u < v.shape[0]]
    return float(np.mean(v[idx, n])) if idx else float("nan")


def _image_snr(gt, seq, cues, t: int, n: int, noise: float) -> float:
    R, tc, K = (np.asarray(x, np.float64) for x in (seq.R_w2c, seq.t_w2c, seq.K))
    uv = project(world_to_camera(np.asarray(gt.coco17, np.float64), R, tc), K)[:, ANKLE[n]]
    s = np.concatenate(([0.0], np.linalg.norm(np.diff(uv, axis=0), axis=-1)))
    depth = _around(s[:, None], t, 0) - s[t]
    return depth / max(noise, 1e-9)


def _kp_noise(gt, seq, cues) -> float:
    R, tc, K = (np.asarray(x, np.float64) for x in (seq.R_w2c, seq.t_w2c, seq.K))
    uv = project(world_to_camera(np.asarray(gt.coco17, np.float64), R, tc), K)[:, 15:17]
    err = np.asarray(cues.kp2d, np.float64)[:, 15:17] - uv
    return float(np.sqrt(np.mean(np.sum(np.diff(err, axis=0) ** 2, -1))))


def case_rows(gt, seq, cues, f_init, f_ref, brief: int, sigma: float, exact: bool) -> list[list[float]]:
    fps = gt.fps
    vg, vi, vr = speeds(gt.feet, fps), speeds(f_init, fps), speeds(f_ref, fps)
    vgs = speeds(_gauss(np.asarray(gt.feet, np.float64), sigma), fps)
    still = vg < 0.1
    short, _ = run_masks(still, 2, brief)
    pop = (vr > 0.2) & still & short
    ag, ar = _acc(np.asarray(gt.feet, np.float64), fps), _acc(f_ref, fps)
    va = speeds(np.asarray(gt.coco17, np.float64)[:, 15:17], fps)
    noise = _kp_noise(gt, seq, cues) if exact else float("nan")
    rows = []
    for t, n in zip(*np.nonzero(pop)):
        ar_ = _around(vr, t, n)
        ag_ = _around(vg, t, n)
        rows.append([vg[t, n], vgs[t, n], vi[t, n], vr[t, n], 1 - vr[t, n] / ar_, 1 - vg[t, n] / ag_,
                     ar[t, n] / max(ag[t, n], 1e-6), float(va[t, ANKLE[n] - 15] < 0.1),
                     _image_snr(gt, seq, cues, t, n, noise) if exact else float("nan")])
    return rows


def _summary(rows) -> str:
    if not rows:
        return f"{0:5d}" + "".join(f" {'-':>8s}" for _ in COLS[1:])
    r = np.asarray(rows)
    med = [np.nanmedian(r[:, i]) if np.isfinite(r[:, i]).any() else float("nan") for i in range(r.shape[1])]
    med[7] = float(np.mean(r[:, 7]))  # a share, not a median
    return f"{len(rows):5d}" + "".join(f" {m:8.3f}" for m in med)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/exact")
    ap.add_argument("--settings", default="off,on")
    ap.add_argument("--brief", type=int, default=6)
    ap.add_argument("--sigma", type=float, default=1.5)
    a = ap.parse_args()
    torch.set_num_threads(1)
    specs = a.settings.split(",")
    tot = {s: [] for s in specs}
    print("clip init key setting | " + " ".join(f"{c:>8s}" for c in COLS))
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        f_init = fk(body, seq)[1]
        for s in specs:
            out, _ = refine_capture(seq, body, cues, setting(s))
            rows = case_rows(gt, seq, cues, f_init, fk(body, out)[1], a.brief, a.sigma, key.endswith("/exact"))
            tot[s] += rows
            print(f"{ci} {init:5s} {key:13s} {s:18s} | {_summary(rows)}", flush=True)
    print("all cases (medians; ankle: share)")
    for s in specs:
        print(f"{s:18s} | {_summary(tot[s])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
