"""One shape task of benchmarks/shape_estimate.py taken apart: the init's depth error over time, the planted-foot
rays' frames and bias, and what the 2D size factor sees (docs/results.md, "Body shape", round 7).

    PYTHONPATH=src python benchmarks/shape_diagnose.py --seed 5 --clip 1 --scene moving --init gvhmr --stature 0.9

Exact camera, floor at the true floor (``--camera-source exact --floor-ground gt``), the round-6 rule, the planted
test of ``--floor-still`` (default :data:`htd_refine.optim.shape.FLOOR_STILL`; ``image``: rounds 4-7).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _task(a):
    import shape_estimate as se
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_cues, make_scene_for, simulate_init
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools

    test, train = dev_pools(None, max(4, a.clip + 1), 4, 240)
    cfg = BenchConfig(scenes=[a.scene], inits=[a.init], seed=a.seed, cues="sim", progress=False)
    body = SkeletonBody(family=test[0].family)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg)
    b_true = se.stature_betas(body, a.stature)
    gt = se.reshape_gt(test[a.clip], body, b_true)
    scene = make_scene_for(gt, a.scene, a.seed, a.clip)
    init = simulate_init(gt, scene, a.init, a.seed, a.clip, body, source="exact")
    cues = make_cues(gt, scene, init, cfg, a.clip, ranges)
    s_in = init.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, betas=None)
    return gt, scene, s_in, body, se.floor_height("gt", gt, s_in, body)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--clip", type=int, default=1, help="index in the dev pool's test clips")
    ap.add_argument("--scene", default="moving")
    ap.add_argument("--init", default="gvhmr")
    ap.add_argument("--stature", type=float, default=0.9)
    ap.add_argument("--floor-still", choices=("image", "world"), default=None,
                    help="the rays' planted test (default: optim.shape.FLOOR_STILL, refine --ground y=H's)")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import torch

    torch.set_num_threads(1)
    from htd_refine.body import pose_sequence
    from htd_refine.conventions import world_to_camera
    from htd_refine.optim import shape_floor as sf
    from htd_refine.optim.shape import (
        FLOOR_RULE,
        FLOOR_STILL,
        ShapeEstimate,
        _bone_factors,
        _frame_size,
        estimate_shape,
    )

    still = a.floor_still or FLOOR_STILL

    gt, scene, s_in, body, fy = _task(a)
    est2d = estimate_shape(s_in, body)
    est = estimate_shape(s_in, body, floor=True, floor_y=fy, floor_rule=FLOOR_RULE, floor_still=still)
    print(f"{gt.name} {a.scene} {a.init} x{a.stature}: 2D estimate x{est2d.stature:.3f}, with the floor "
          f"x{est.stature:.3f} ({est.floor})")
    T, idx = s_in.num_frames, np.arange(s_in.num_frames)
    R, t = np.asarray(scene.R_w2c, np.float64), np.asarray(scene.t_w2c, np.float64)
    with torch.no_grad():
        ci = pose_sequence(body, s_in).coco17.double().numpy()
    ratio = world_to_camera(ci, R, t)[..., 2] / world_to_camera(np.asarray(gt.coco17, np.float64), R, t)[..., 2]
    print(f"init depth / true depth, hips: median x{np.median(ratio[:, 11:13]):.3f}; per 20 frames "
          f"{np.round([np.median(ratio[i:i + 20, 11:13]) for i in range(0, T, 20)], 3).tolist()}")
    bb = None if est2d.betas is None else torch.as_tensor(est2d.betas)
    f, _, rows = sf._planted_ray_factors(s_in, body, idx, bb, 0.5, 0.25, 5.0, fy, "both", still)
    true_at = np.median(np.concatenate([ratio[rows, j] for j in (15, 16)]))  # both ankles at the rays' frames
    print(f"{f.size} rays at frames {np.unique(rows).tolist()}")
    print(f"rays' median x{np.median(f):.3f}; the init's true ankle depth error at their frames x{true_at:.3f}, "
          f"over every frame x{np.median(ratio[:, 15:17]):.3f}")
    _, used, per = _bone_factors(s_in, body, ShapeEstimate(), 0.5, 25.0, 10, 600)
    g = _frame_size(per, used)
    print(f"2D size factor, every frame / the rays' frames: x{sf._transport(g, rows, sf.TRANSPORT_SIGMA_FRAMES):.3f} "
          f"(the true depth's: x{np.median(ratio[:, 15:17]) / true_at:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
