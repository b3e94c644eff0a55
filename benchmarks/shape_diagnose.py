"""One shape task of benchmarks/shape_estimate.py taken apart: the init's depth error over time, the planted-foot
rays' frames and bias, and what the 2D size factor sees (docs/results.md, "Body shape", round 7).

    PYTHONPATH=src python benchmarks/shape_diagnose.py --seed 5 --clip 1 --scene moving --init gvhmr --stature 0.9
    # round 9: every task of a seed, the rays' bias against the init's true ankle depth error and its cause, the
    # posed ankle height where the ray meets the floor against the truth's (docs/results.md, "Body shape", round 9)
    PYTHONPATH=src python benchmarks/shape_diagnose.py --bias --seed 0 [--json /tmp/bias0.json]

Exact camera, floor at the true floor (``--camera-source exact --floor-ground gt``), the round-6 rule, the planted
test of ``--floor-still`` (default :data:`htd_refine.optim.shape.FLOOR_STILL`; ``image``: rounds 4-7), the transport
of :data:`htd_refine.optim.shape.FLOOR_TRANSPORT` (refine's; off).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _tasks(seed, clips, scenes, inits, statures):
    """Yield ``(stature, clip index, scene kind, init, gt, scene, s_in, body, floor y)``, the tasks of
    benchmarks/shape_estimate.py (exact camera, floor at the true floor)."""
    import shape_estimate as se
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_cues, make_scene_for, simulate_init
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools

    test, train = dev_pools(None, max(4, max(clips) + 1), 4, 240)
    cfg = BenchConfig(scenes=list(scenes), inits=list(inits), seed=seed, cues="sim", progress=False)
    body = SkeletonBody(family=test[0].family)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg)
    for f in statures:
        b_true = se.stature_betas(body, f)
        for ci in clips:
            gt = se.reshape_gt(test[ci], body, b_true)
            for kind in scenes:
                scene = make_scene_for(gt, kind, seed, ci)
                for init_kind in inits:
                    init = simulate_init(gt, scene, init_kind, seed, ci, body, source="exact")
                    cues = make_cues(gt, scene, init, cfg, ci, ranges)
                    s_in = init.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, betas=None)
                    yield f, ci, kind, init_kind, gt, scene, s_in, body, se.floor_height("gt", gt, s_in, body)


def _task(a):
    return next(_tasks(a.seed, [a.clip], [a.scene], [a.init], [a.stature]))[4:]


def _bias_row(gt, scene, s_in, body, fy, still) -> dict:
    """One task's rays against the truth: their median factor, the init's true ankle depth error at their frames, the
    median of their ratio (the rays' bias), and the posed ankle height they meet the floor at against the truth's."""
    import torch

    from htd_refine.conventions import world_to_camera
    from htd_refine.optim import shape_floor as sf
    from htd_refine.optim.shape import estimate_shape

    est2d = estimate_shape(s_in, body)
    bb = None if est2d.betas is None else torch.as_tensor(est2d.betas)
    det: dict = {}
    f, _, rows = sf._planted_ray_factors(s_in, body, np.arange(s_in.num_frames), bb, 0.5, 0.25, 5.0, fy, "both", still,
                                         det)
    if f.size == 0:
        return {"rays": 0}
    j = np.asarray(sf.ANKLES)[det["side"]]
    R, t = np.asarray(scene.R_w2c, np.float64), np.asarray(scene.t_w2c, np.float64)
    gc = np.asarray(gt.coco17, np.float64)
    z_true = world_to_camera(gc, R, t)[rows, j, 2]
    with torch.no_grad():
        ci = sf._rows(s_in, body, np.arange(s_in.num_frames), bb).coco17.double().numpy()
    z_init = world_to_camera(ci, np.asarray(s_in.R_w2c, np.float64), np.asarray(s_in.t_w2c, np.float64))[rows, j, 2]
    true_f = z_init / z_true
    h_true = gc[rows, j, 1] - fy
    return {"rays": int(f.size), "ray_factor": float(np.median(f)), "true_factor": float(np.median(true_f)),
            "bias": float(np.median(f / true_f)), "ankle_h_cm": float(100 * np.median(det["ankle_h"])),
            "true_ankle_h_cm": float(100 * np.median(h_true)),
            "dh_cm": float(100 * np.median(det["ankle_h"] - h_true)),
            "camera_h_range_cm": float(100 * np.ptp(det["camera_h"])),
            "camera_above_ankle_m": float(np.median(det["camera_h"] - h_true))}


def bias_table(a) -> int:
    """``--bias``: :func:`_bias_row` for every task of ``--seed``; the rays' bias against the ankle-height error."""
    from htd_refine.optim.shape import FLOOR_STILL

    rows = []
    for f, ci, kind, init, gt, scene, s_in, body, fy in _tasks(a.seed, range(4), ("static", "moving"),
                                                                ("tram", "gvhmr"), (0.9, 1.0, 1.1)):
        r = {"stature": f, "clip": gt.name, "scene": kind, "init": init, **_bias_row(gt, scene, s_in, body, fy,
                                                                                    a.floor_still or FLOOR_STILL)}
        rows.append(r)
        if r["rays"]:
            print(f"x{f:g} {gt.name[:16]:16s} {kind:6s} {init:5s} {r['rays']:3d} rays: x{r['ray_factor']:.3f}, "
                  f"true x{r['true_factor']:.3f}, bias x{r['bias']:.3f}; ankle height {r['ankle_h_cm']:.1f} cm, "
                  f"the truth's {r['true_ankle_h_cm']:.1f} ({r['dh_cm']:+.1f}); camera height range "
                  f"{r['camera_h_range_cm']:.1f} cm", flush=True)
    ok = [r for r in rows if r["rays"]]
    b = np.log([r["bias"] for r in ok])
    # the log bias an ankle height dh too high predicts: the ray meets the floor dh higher, at a depth shorter by
    # dh / (camera height above the ankle)
    pred = np.array([r["dh_cm"] / 100 / r["camera_above_ankle_m"] for r in ok])
    print(f"rays' bias: rms {100 * np.sqrt(np.mean(b**2)):.2f} %, range x{np.exp(b.min()):.3f}-x{np.exp(b.max()):.3f}; "
          f"the ankle-height error's share: r = {np.corrcoef(b, pred)[0, 1]:.2f}, rms of what it leaves "
          f"{100 * np.sqrt(np.mean((b - pred) ** 2)):.2f} %; camera height range over a clip's rays at most "
          f"{max(r['camera_h_range_cm'] for r in ok):.1f} cm")
    if a.json:
        from htd_refine.io.atomic import save_json

        save_json(a.json, {"seed": a.seed, "rows": rows})
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--clip", type=int, default=1, help="index in the dev pool's test clips")
    ap.add_argument("--scene", default="moving")
    ap.add_argument("--init", default="gvhmr")
    ap.add_argument("--stature", type=float, default=0.9)
    ap.add_argument("--floor-still", choices=("image", "world"), default=None,
                    help="the rays' planted test (default: optim.shape.FLOOR_STILL, refine --ground y=H's)")
    ap.add_argument("--bias", action="store_true", help="every task of --seed: the rays' bias and its cause")
    ap.add_argument("--json", type=Path, help="--bias: the rows as JSON")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import torch

    torch.set_num_threads(1)
    if a.bias:
        return bias_table(a)
    from htd_refine.body import pose_sequence
    from htd_refine.conventions import world_to_camera
    from htd_refine.optim import shape_floor as sf
    from htd_refine.optim.shape import (
        FLOOR_RULE,
        FLOOR_STILL,
        FLOOR_TRANSPORT,
        ShapeEstimate,
        _bone_factors,
        _frame_size,
        estimate_shape,
    )

    still = a.floor_still or FLOOR_STILL

    gt, scene, s_in, body, fy = _task(a)
    est2d = estimate_shape(s_in, body)
    est = estimate_shape(s_in, body, floor=True, floor_y=fy, floor_rule=FLOOR_RULE, floor_still=still,
                         floor_transport=FLOOR_TRANSPORT)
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
