"""Where the soft contact term's extra reprojection comes from on the real GVHMR demos (issue 21, round 4).

For each demo, refine with the contact term off and with a setting (default :meth:`ContactEnergyConfig.on`), and
print: the reprojection (px, ViTPose conf > 0.5) per joint group and its change; the change on the frames where the
term holds a foot (p ≥ 0.5) and elsewhere; the body's mean 2D shift (the whole body moved) against the feet's own
change; and the keypoint evidence of the held foot-frames: the ankle keypoint's image motion against the motion a
static world point at the init's ankle would have (``htd_refine.optim.contact_evidence.keypoint_motion_z``), in units
of the keypoint's noise, i.e. how many of the frames the term holds the keypoints say move.

    python benchmarks/feet_contact_evidence.py [--data DIR] [--setting SPEC] [--setting2 SPEC]
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402

from htd_refine.body import SkeletonBody, pose_sequence  # noqa: E402
from htd_refine.conventions import project, world_to_camera  # noqa: E402
from htd_refine.cues.predict import predict_cues  # noqa: E402
from htd_refine.data import data_dir  # noqa: E402
from htd_refine.io.readers import read_input  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig, energy_contact, refine  # noqa: E402
from htd_refine.optim.contact_evidence import keypoint_motion_z  # noqa: E402

GROUPS = {"head": range(0, 5), "arms": range(5, 11), "hips": (11, 12), "knees": (13, 14), "ankles": (15, 16)}


def reproj(body, seq) -> np.ndarray:
    """(T,17) px error, NaN where conf ≤ 0.5."""
    o = pose_sequence(body, seq)
    d = seq.torch(dtype=torch.float64)
    uv = project(world_to_camera(o.coco17.double(), d["R_w2c"], d["t_w2c"]), d["K"]).numpy()
    err = np.linalg.norm(uv - seq.kp2d, axis=-1)
    err[seq.kp2d_conf <= 0.5] = np.nan
    return err, uv


def run(seq, body, cues, contact):
    captured = {}
    orig = energy_contact.make_contact_term

    def grab(*a, **k):
        term = orig(*a, **k)
        captured["term"] = term
        return term

    energy_contact.make_contact_term = grab
    try:
        rc = RefineConfig(progress=False, solver=SolverConfig(method="lm"))
        rc = replace(rc, energy=replace(rc.energy, contact=contact))
        res = refine(seq, body, cues, rc)
    finally:
        energy_contact.make_contact_term = orig
    return res.sequence, captured.get("term")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(data_dir()))
    ap.add_argument("--setting", default="on")
    ap.add_argument("--demos", default="", help="comma-separated demo folder names (default: all)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    demos = sorted(Path(args.data, "hmr_outputs").glob("gvhmr_demo*/hmr4d_results.pt"))
    if not demos:
        print(f"no GVHMR outputs under {args.data}/hmr_outputs: nothing to measure", file=sys.stderr)
        return 0
    for path in demos:
        if args.demos and path.parent.name not in args.demos.split(","):
            continue
        seq = read_input(path)
        body = SkeletonBody(seq.family)
        cues = predict_cues(seq)
        off, _ = run(seq, body, cues, setting("off"))
        on, term = run(seq, body, cues, setting(args.setting))
        e0, uv0 = reproj(body, off)
        e1, uv1 = reproj(body, on)
        name = path.parent.name
        print(f"{name}: reprojection off {np.nanmean(e0):.2f} -> {args.setting} {np.nanmean(e1):.2f} px")
        n_ok = np.isfinite(e0).sum()
        for g, idx in GROUPS.items():
            idx = list(idx)
            d = np.nansum(e1[:, idx] - e0[:, idx]) / n_ok
            print(f"  {g:7s} off {np.nanmean(e0[:, idx]):6.2f} on {np.nanmean(e1[:, idx]):6.2f}  "
                  f"share of the mean's change {d:+.3f} px")
        p = term.p.numpy()
        held = p.max(1) >= 0.5
        de = np.nanmean(e1 - e0, axis=1)
        print(f"  frames with a held foot: {held.mean() * 100:.0f} %; change there {np.nanmean(de[held]):+.2f} "
              "px/joint, "
              f"elsewhere {np.nanmean(de[~held]):+.2f}")
        shift = np.linalg.norm(np.nanmean(uv1 - uv0, axis=1), axis=-1)
        foot = np.linalg.norm(uv1[:, 15:17] - uv0[:, 15:17], axis=-1).mean(1)
        print(f"  body mean 2D shift on - off: median {np.median(shift):.2f} px, p90 {np.percentile(shift, 90):.2f}; "
              f"ankles' own shift median {np.median(foot):.2f}, p90 {np.percentile(foot, 90):.2f}")
        worst = np.argsort(-np.nan_to_num(de))[:8]
        print("  worst frames (t: change px/joint, p L/R, ankles' shift px):",
              ", ".join(f"{t}: {de[t]:+.1f} {p[t, :2].max():.2f}/{p[t, 2:].max():.2f} {foot[t]:.1f}" for t in worst))
        z = keypoint_motion_z(seq.kp2d, seq.kp2d_conf, term_feet(body, seq), seq.R_w2c, seq.t_w2c,
                                             seq.K)
        for side, (a, b) in (("left", (0, 2)), ("right", (2, 4))):
            hp = p[:, a:b].max(1) >= 0.5
            zz = z[:, 0 if side == "left" else 1]
            print(f"  {side} foot held {hp.mean() * 100:4.0f} % of frames; keypoint z on them: median "
                  f"{np.median(zz[hp]):.2f}, > 2: {(zz[hp] > 2).mean() * 100:.0f} %, "
                  f"> 3: {(zz[hp] > 3).mean() * 100:.0f} %;"
                  f" z where not held: median {np.median(zz[~hp]) if (~hp).any() else float('nan'):.2f}")
        if term.normal is not None:
            n = term.normal.numpy()
            for lab, sq in (("off", off), ("on", on)):
                h = pose_sequence(body, sq).feet.double().numpy() @ n - term.height
                print(f"  {lab}: median height above the term's ground (mm; L toe, L heel, R toe, R heel): "
                      + ", ".join(f"{1000 * v:.0f}" for v in np.median(h, 0)))
            print(f"  term ground: normal {np.round(n, 3).tolist()}, height {term.height:.3f} m, tol {term.tol:.4f}")
        bad = (z > 2.0) & np.stack((p[:, :2].max(1) >= 0.5, p[:, 2:].max(1) >= 0.5), 1)
        if bad.any():
            print(f"  change on held frames with z > 2: {np.nanmean(de[bad.any(1)]):+.2f} px/joint; "
                  f"held with z <= 2: {np.nanmean(de[held & ~bad.any(1)]):+.2f}")
    return 0


def term_feet(body, seq) -> np.ndarray:
    """(T,2,3) the init's ankles (world, m)."""
    o = pose_sequence(body, seq)
    return o.coco17[:, 15:17].double().numpy()


if __name__ == "__main__":
    sys.exit(main())
