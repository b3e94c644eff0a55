#!/usr/bin/env python
"""Calibrate the simulated HMR error models and cue noise against the paper's baseline rows.

Retargets a few real mocap clips (``$HTD_REFINE_DATA/mocap``, default ``<repo>/../shared/data``),
films them with EMDB-like moving and RICH-like static cameras, simulates each error model
with several seeds and prints target vs measured metrics (``htd_refine.metrics``).
Also prints simulated-cue PCE and 2D PCK vs the paper's numbers.

    PYTHONPATH=src python scripts/calibrate_sims.py [--clips N] [--seeds S]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

from htd_refine.bench import cues_sim, retarget, scenes, simulate
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import accel_2d, compute_motion_metrics, pck

# Paper Table 1 (EMDB), Table 2 (RICH), Table 4 (TRAM w/o filter, EMDB).
TARGETS = {
    ("moving", "tram"): dict(
        jitter=96.0, fs=18.2, mpjve=0.8, mpjae=27.2, wa_mpjpe=80.6, w_mpjpe=223.4, rte=1.5, pa_mpjpe=36.4
    ),
    ("moving", "tram_filter"): dict(
        jitter=25.1, fs=12.0, mpjve=0.6, mpjae=12.3, wa_mpjpe=78.8, w_mpjpe=221.3, rte=1.5, pa_mpjpe=36.4
    ),
    ("moving", "gvhmr"): dict(jitter=17.2, fs=4.0, mpjve=0.6, mpjae=10.4, wa_mpjpe=118.7, w_mpjpe=292.7, rte=2.1),
    ("moving", "human3r"): dict(jitter=529.6, fs=60.0, mpjve=2.9, mpjae=143.3, wa_mpjpe=169.0, w_mpjpe=367.1, rte=2.2),
    ("static", "tram_filter"): dict(jitter=18.7, fs=12.9, mpjve=0.6, mpjae=8.7, wa_mpjpe=103.6, w_mpjpe=168.4, rte=2.7),
    ("static", "gvhmr"): dict(jitter=13.0, fs=3.3, mpjve=0.4, mpjae=6.8, wa_mpjpe=77.4, w_mpjpe=124.0, rte=2.5),
}
CLIPS = [
    "bandai_namco_1/data/dataset-1_walk_proud_001.bvh",
    "bandai_namco_2/data/dataset-2_walk_elderly_003.bvh",
    "bandai_namco_1/data/dataset-1_walk-back_sad_001.bvh",
    "bandai_namco_2/data/dataset-2_walk-turn-right_masculine_006.bvh",
    "bandai_namco_1/data/dataset-1_kick_normal_001.bvh",
    "cmu_131_bvh/131_01.bvh",
    "cmu_131_bvh/131_02.bvh",
    "bandai_namco_1/data/dataset-1_slash_normal_002.bvh",
]
KEYS = ("jitter", "fs", "mpjve", "mpjae", "wa_mpjpe", "w_mpjpe", "rte", "pa_mpjpe")


def data_root() -> Path:
    return Path(os.environ.get("HTD_REFINE_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def load(path: Path):
    try:
        from htd_refine.mocap import load_clip  # the loaders' entry point, once it exists
        return load_clip(path)
    except ImportError:
        from htd_refine.mocap.bvh import load_bvh
        return load_bvh(path)


def save_gt(path: Path, gt) -> None:
    from dataclasses import asdict

    from htd_refine.io.atomic import save_npz

    d = {k: v for k, v in asdict(gt).items() if isinstance(v, np.ndarray)}
    save_npz(path, **d, scalars=np.array([gt.fps, gt.scale, gt.fit_error_mm_mean, gt.fit_error_mm_max, gt.seconds]),
             name=np.array(gt.name), family=np.array(gt.family))


def load_gt(path: Path):
    with np.load(path) as z:
        fps, scale, e_mean, e_max, sec = z["scalars"]
        return retarget.GroundTruth(
            name=str(z["name"]),
            global_orient=z["global_orient"],
            body_pose=z["body_pose"],
            transl=z["transl"],
            joints=z["joints"],
            coco17=z["coco17"],
            feet=z["feet"],
            fps=float(fps),
            scale=float(scale),
            family=str(z["family"]),
            fit_error_mm_mean=float(e_mean),
            fit_error_mm_max=float(e_max),
            seconds=float(sec),
        )


def fk(body, seq):
    d = seq.torch()
    with torch.no_grad():
        o = body(d["global_orient"], d["body_pose"], d["transl"])
    return o.joints.double().numpy(), o.feet.double().numpy()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=len(CLIPS))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--cache", type=Path, default=None, help="folder to cache retargeted GT (npz) between runs")
    a = ap.parse_args(argv)
    root = data_root() / "mocap"
    if not root.is_dir():
        sys.exit(f"no mocap data at {root} (set HTD_REFINE_DATA)")
    body = SkeletonBody(family="smplx")
    gts = []
    for rel in CLIPS[: a.clips]:
        cached = a.cache / (Path(rel).stem + f"_{a.max_frames}.npz") if a.cache else None
        if cached is not None and cached.exists():
            gts.append(load_gt(cached))
            continue
        clip = load(root / rel)
        n = int(a.max_frames * clip.fps / 30.0)  # keep runs short; the tables are per-frame means anyway
        if clip.num_frames > n:
            clip = clip.subclip(0, n)
        gt = retarget.retarget_clip(clip, body)
        if cached is not None:
            save_gt(cached, gt)
        print(f"retarget {clip.name:45s} T={gt.num_frames:4d} scale={gt.scale:.3f} fit={gt.fit_error_mm_mean:.1f} mm "
              f"(max {gt.fit_error_mm_max:.0f}) {gt.seconds:.1f}s", flush=True)
        gts.append(gt)
    gt_jit = np.mean(
        [
            compute_motion_metrics({"joints_world": g.joints}, {"joints_world": g.joints}, fps=g.fps)["jitter"]
            for g in gts
        ]
    )
    print(f"GT jitter (10 m/s^3): {gt_jit:.1f}\n")
    rows = []
    for (kind, model_name), target in TARGETS.items():
        model = simulate.MODELS[model_name]()
        ms = []
        for i, gt in enumerate(gts):
            for s in range(a.seeds):
                rng = np.random.default_rng(1000 * i + s)
                sc = scenes.make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, rng)
                seq = simulate.simulate(gt, sc, model, rng)
                pj, pf = fk(body, seq)
                ms.append(
                    compute_motion_metrics(
                        {"joints_world": pj, "feet_world": pf, "R_w2c": seq.R_w2c, "t_w2c": seq.t_w2c},
                        {"joints_world": gt.joints, "feet_world": gt.feet, "R_w2c": sc.R_w2c, "t_w2c": sc.t_w2c},
                        fps=gt.fps,
                    )
                )
        meas = {k: float(np.nanmean([m[k] for m in ms])) for k in KEYS}
        rows.append((kind, model_name, target, meas))
    hdr = f"{'camera':7s} {'model':12s} {'':8s} " + " ".join(f"{k:>9s}" for k in KEYS)
    print(hdr)
    for kind, name, target, meas in rows:
        print(
            f"{kind:7s} {name:12s} {'target':8s} "
            + " ".join(f"{target[k]:9.1f}" if k in target else f"{'-':>9s}" for k in KEYS)
        )
        print(f"{'':7s} {'':12s} {'measured':8s} " + " ".join(f"{meas[k]:9.1f}" for k in KEYS))

    # cues
    print("\ncue calibration (EMDB-like moving camera; ranges pooled over the clips)")
    rng = np.random.default_rng(0)
    scs = [
        scenes.make_scene("moving", g.joints[:, 0], g.coco17, g.fps, np.random.default_rng(i))
        for i, g in enumerate(gts)
    ]
    vr, ar = cues_sim.reference_ranges(gts, scs)
    print(f"  PCE range: vel [{vr[0]:.2f}, {vr[1]:.2f}] m/s, acc [{ar[0]:.1f}, {ar[1]:.1f}] m/s^2")
    vp, vg, ap_, ag, kp, kg = [], [], [], [], [], []
    for g, sc in zip(gts, scs):
        cues, truth = cues_sim.simulate_cues(g, sc, rng, vel_range=vr, acc_range=ar)
        c = cues if isinstance(cues, dict) else vars(cues)
        vp.append(c["vel"].ravel())
        vg.append(truth["vel_gt"].ravel())
        ap_.append(c["acc"].ravel())
        ag.append(truth["acc_gt"].ravel())
        kp.append(c["kp2d"])
        kg.append(truth["kp2d_gt"])
    pv = cues_sim.pce(np.concatenate(vp), np.concatenate(vg), *vr)
    pa = cues_sim.pce(np.concatenate(ap_), np.concatenate(ag), *ar)
    t = cues_sim.PCE_TARGETS["emdb"]
    print(
        "  velocity     PCE@.10/.05/.01 target "
        + "/".join(f"{x:.1f}" for x in t["vel"])
        + "  measured "
        + "/".join(f"{pv[k]:.1f}" for k in cues_sim.TAUS)
    )
    print(
        "  acceleration PCE@.10/.05/.01 target "
        + "/".join(f"{x:.1f}" for x in t["acc"])
        + "  measured "
        + "/".join(f"{pa[k]:.1f}" for k in cues_sim.TAUS)
    )
    K, G = np.concatenate(kp), np.concatenate(kg)
    acc2d = float(np.mean([accel_2d(a, b) for a, b in zip(kp, kg)]))  # per clip: no difference straddles two clips
    print(f"  2D PCK@10/@5 target 95.5/78.8 (ViTPose-L, EMDB) measured {pck(K, G, 10):.1f}/{pck(K, G, 5):.1f}; "
          f"2D ACCEL target 4.9 px/frame^2 measured {acc2d:.2f}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
