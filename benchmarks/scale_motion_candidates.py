"""How far is each short-clip scale candidate from the right layout scale? (issue 25, stress scenarios)

    PYTHONPATH=src python benchmarks/scale_motion_candidates.py --seeds 0,1

For every task of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales
0.5,2``: 6 clips x static/moving x roots/exact/slam x TRAM-/GVHMR-/Human3R-like), before any refinement:
the right scale (1 / the simulated layout scale), keypoint size's median ``k``
(:func:`htd_refine.optim.scale.scale_from_keypoint_size`), the image-motion fit's σ and its standard error
(:func:`htd_refine.optim.scale_motion.fit_layout_and_offset`) and the injected camera-space offset.
The summary: per init and scene, the mean |log(candidate / right)| and how many tasks miss by more than
0.15, for no scale, ``k``, σ and the rule of :func:`~htd_refine.optim.scale_motion.motion_scale` (both beyond
±7 % on the same side: √(k σ); else none), each with the ±7 % dead band and the [0.5, 2] bounds.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import stress_cases, stress_pools  # noqa: E402


def _db(x, d=0.07):
    x = np.clip(x, 0.5, 2.0)
    return np.where(np.abs(np.log(x)) < d, 1.0, x)


def _candidates(k, sg):
    same = np.sign(np.log(k)) == np.sign(np.log(sg))
    both = (np.abs(np.log(k)) >= 0.07) & (np.abs(np.log(sg)) >= 0.07)
    return {"none": np.ones_like(k), "keypoint size": _db(k), "sigma": _db(sg),
            "rule": np.where(same & both, _db(np.sqrt(k * sg)), 1.0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from htd_refine.conventions import world_to_camera
    from htd_refine.optim.scale import scale_from_keypoint_size
    from htd_refine.optim.scale_motion import fit_layout_and_offset

    pools = stress_pools()
    if pools is None:
        return 2
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        for _, gt, kind, _, source, init, seq, cues, body in stress_cases(seed, pools):
            d = seq.torch(dtype=torch.float32)
            with torch.no_grad():
                o = body(d["global_orient"], d["body_pose"], d["transl"], None)
            R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
            K = np.broadcast_to(np.asarray(seq.K, np.float64), (len(R), 3, 3)).copy()
            kp, conf = np.asarray(cues.kp2d, np.float64), np.asarray(cues.kp2d_conf, np.float64)
            k = scale_from_keypoint_size(o.coco17.double(), torch.from_numpy(R), torch.from_numpy(t),
                                         torch.from_numpy(K), kp, conf).raw_scale
            fit = fit_layout_and_offset(world_to_camera(o.coco17.double().numpy(), R, t),
                                        world_to_camera(o.joints[:, 0].double().numpy(), R, t), K, kp, conf)
            if fit is None:
                continue
            right = 1.0 / float(seq.meta.get("camera_scale", 1.0))
            off = seq.meta.get("camera_space_offset_m") or [0.0, 0.0, 0.0]
            rows.append((init, kind, right, k, fit["sigma"]))
            print(f"seed {seed} {init:7s} {kind}/{source:5s} {gt.name[:16]:16s} right {right:.2f} "
                  f"k {k:.2f} sigma {fit['sigma']:.2f} se {fit['se']:.3f} "
                  f"offset {off[0]:+.2f} {off[1]:+.2f} {off[2]:+.2f} m", flush=True)
    print("\nmean |log(candidate / right)| / tasks off by more than 0.15")
    for init in ("tram", "gvhmr", "human3r", "all"):
        for kind in ("static", "moving"):
            sel = [r for r in rows if (init == "all" or r[0] == init) and r[1] == kind]
            if not sel:
                continue
            right, k, sg = (np.array([r[i] for r in sel]) for i in (2, 3, 4))
            cells = []
            for name, c in _candidates(k, sg).items():
                err = np.abs(np.log(c / right))
                cells.append(f"{name} {err.mean():.3f}/{int((err > 0.15).sum())}")
            print(f"{init:7s} {kind:6s} {len(sel):3d} tasks: " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
