"""Where the solve's pops come from (issue 21, round 10): each source of the solve's foot error swapped for the truth.

Round 9 (``feet_pops_lock.py``) found that on 95 % of the pops the solve's own foot, before the post-processing,
already moves faster than 0.2 m/s where the GT's is slower than 0.1 m/s. This script splits that error by its
source. For each dev case (``htd-refine bench``'s simulation: same clips, seeds, cues and inits as
``feet_contacts_diag.dev_cases``) it runs the **solve only** (``postproc=False``, the default energy, LM) once per
variant, each variant replacing *one* input of the solve by its truth (or one weight), everything else as drawn:

* ``base``: as the bench draws it;
* ``init_nojitter``: the init drawn with its per-frame (white) error parts at 0 (TRAM-like ``pose_white_deg``,
  ``orient_white_deg``, ``depth_white_m``, ``lateral_white_m``; GVHMR-like ``pose_white_deg``), the same random
  draws otherwise (``colored_noise`` draws before it scales), so its biases stay: the init's jitter passing through
  (E_reg ties the solve to the init, λ_reg 1e4);
* ``init_nobias``: the init's slow local-pose error (``pose_bias_deg``, correlated over 15–20 frames) at 0: a
  joint angle drifting over half a second moves a planted foot at ~0.1 m/s; ``init_nopose``: both the white and
  the slow local-pose error at 0 (the root's, the orientation's and the camera's errors stay); ``init_exact``: every
  float field of the model at 0 (the init is the GT, up to the camera source's error): what the cues give alone;
* ``feet_gt`` / ``legs_gt``: the init's local angles of the ankles and feet (with ``legs_gt`` also the hips and
  knees) replaced by the GT's, the rest of the init as drawn; ``feet_lowpass``: the init's own ankle and foot angles
  low-passed (σ 2 frames): no cue sees a toe or a heel (COCO-17 stops at the ankle), so only E_reg (to the init)
  and E_jerk hold the foot's rotation;
* ``vel_feet`` / ``acc_feet``: the velocity / acceleration cue of the two COCO ankles (the only foot joints the cues
  have) replaced by the GT's camera-space finite differences (``simulate_cues``' own truth, same draw);
* ``dyn_all``: both cues exact on all 17 joints;
* ``kp_feet`` / ``kp_all``: the 2D keypoints exact (the GT's projection) at the ankles / everywhere, confidences
  as drawn;
* ``jerk_x10``, ``acc_w0``, ``reg_x0.1``: λ_jerk × 10 (E_smooth), λ_A = 0 (E_A off), λ_reg × 0.1;
* ``reg_lp1`` / ``reg_lp2`` / ``reg_lp4`` (round 11): E_reg's target the init low-passed by a Gaussian of 1 / 2 / 4
  frames (``ContactTrials.reg_target_sigma``, :mod:`htd_refine.optim.reg_target`), the solve started at the init;
  ``reg_adapt``: λ_reg times the acceleration cue's jerk power over the init's, at most 1 (``reg_adapt``);
  ``reg_adapt_pose`` / ``reg_adapt_legs`` / ``reg_adapt_limbs``: the same factor on θ's pull only / on the legs'
  θ only / on the hips', knees', shoulders' and elbows' θ only (the rest keeps λ_reg);
* ``target_lp1`` / ``target_lp2`` / ``target_lp4`` (not solves): the ``reg_lp`` variants' E_reg target itself, the
  init low-passed, measured as the init is.

Printed per case and variant, and as means over the cases: the solve's pops per 1,000 frames (a toe/heel faster
than 0.2 m/s where the GT's is slower than 0.1 m/s, :func:`htd_refine.metrics.feet.pops`), the mean foot speed
error |v − v_GT| (m/s) on the GT-still foot-frames, and the share of GT-still foot-frames faster than 0.2 m/s;
the init's own figures beside. A source that drives the pops lowers them when it is made exact.

    PYTHONPATH=src python benchmarks/feet_pops_source.py [--clips 0,1,2,3,4,5] [--inits tram,gvhmr]
        [--keys moving/exact,static/roots] [--seed 0] [--variants base,init_nojitter,...] [--json OUT]
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contacts_diag import dev_case_arguments, speeds  # noqa: E402

from htd_refine.bench.cues_sim import simulate_cues  # noqa: E402
from htd_refine.bench.methods import fk  # noqa: E402
from htd_refine.bench.runner import BenchConfig, cue_ranges  # noqa: E402
from htd_refine.bench.simulate import MODELS  # noqa: E402
from htd_refine.bench.task import make_cues, make_scene_for, rng_for, simulate_init  # noqa: E402
from htd_refine.body.skeleton import SkeletonBody  # noqa: E402
from htd_refine.commands.bench import dev_pools  # noqa: E402
from htd_refine.metrics.feet import pops  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig, refine  # noqa: E402

VARIANTS = ("base", "init_nojitter", "init_nobias", "init_nopose", "init_exact", "feet_gt", "legs_gt",
            "feet_lowpass", "vel_feet", "acc_feet", "dyn_all", "kp_feet", "kp_all", "jerk_x10", "acc_w0", "reg_x0.1",
            "reg_lp1", "reg_lp2", "reg_lp4", "reg_adapt", "reg_adapt_pose", "reg_adapt_legs",
            "reg_adapt_limbs")
#: body_pose joint indices (SMPL joint − 1): ankles 7/8 and feet 10/11; with hips 1/2 and knees 4/5
JOINTS = {"feet_gt": [6, 7, 9, 10], "legs_gt": [0, 1, 3, 4, 6, 7, 9, 10], "feet_lowpass": [6, 7, 9, 10]}
ANKLES = (15, 16)  # COCO-17 left / right ankle: the cues' only foot joints
#: the per-frame parts of each init model's error (bench/simulate.py), zeroed by ``init_nojitter``
WHITE = {"tram": ("pose_white_deg", "orient_white_deg", "depth_white_m", "lateral_white_m"),
         "gvhmr": ("pose_white_deg",)}
#: the slow (correlated) local-pose error of both models, zeroed by ``init_nobias``; ``init_nopose``: both
BIAS = ("pose_bias_deg",)


def still_figures(feet: np.ndarray, gt_feet: np.ndarray, fps: float) -> dict:
    """Pops per 1,000 frames, the mean |v − v_GT| (m/s) and the share faster than 0.2 m/s on the GT-still
    (< 0.1 m/s) foot-frames of the four foot points (T,4,3)."""
    v, vg = speeds(feet, fps), speeds(gt_feet, fps)
    still = vg < 0.1
    return {"pops": float(pops(feet, gt_feet, fps)),
            "err": float(np.abs(v - vg)[still].mean()) if still.any() else float("nan"),
            "fast": float((v[still] > 0.2).mean()) if still.any() else float("nan")}


def variant_inputs(name: str, gt, scene, init: str, seed: int, ci: int, body, source: str, cfg, ranges):
    """(init sequence, cues, RefineConfig) of one variant."""
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False, postproc=False)
    zero = {"init_nojitter": WHITE[init], "init_nobias": BIAS, "init_nopose": ("pose_white_deg",) + BIAS,
            "init_exact": _float_fields(MODELS[init]())}.get(name)
    if zero:
        model = MODELS[init](**{k: 0.0 for k in zero})
        seq = _simulate_with(gt, scene, model, init, seed, ci, body, source)
    else:
        seq = simulate_init(gt, scene, init, seed, ci, body, source)
    if name in JOINTS:  # the init's local angles at these joints replaced, after the camera source was made
        seq = _swap_angles(seq, gt, JOINTS[name], name.endswith("_lowpass"))
    cues = make_cues(gt, scene, seq, cfg, ci, ranges)
    if name in ("vel_feet", "acc_feet", "dyn_all", "kp_feet", "kp_all"):
        r = (ranges or {}).get(scene.kind, {})
        _, truth = simulate_cues(gt, scene, rng_for(cfg.seed, ci, scene.kind, None, "cues"),
                                 vel_range=tuple(r["vel"]) if "vel" in r else None,
                                 acc_range=tuple(r["acc"]) if "acc" in r else None)
        joints = list(ANKLES) if name.endswith("_feet") else list(range(17))
        vel, acc, kp = cues.vel.copy(), cues.acc.copy(), cues.kp2d.copy()
        if name in ("vel_feet", "dyn_all"):
            vel[1:, joints] = truth["vel_gt"][1:, joints]
        if name in ("acc_feet", "dyn_all"):
            acc[1:-1, joints] = truth["acc_gt"][1:-1, joints]
        if name.startswith("kp_"):
            kp[:, joints] = truth["kp2d_gt"][:, joints]
        cues = replace(cues, vel=vel.astype(np.float32), acc=acc.astype(np.float32), kp2d=kp.astype(cues.kp2d.dtype))
    w = rc.energy.weights
    if name == "jerk_x10":
        w = replace(w, jerk=10 * w.jerk)
    elif name == "acc_w0":
        w = replace(w, acc=0.0)
    elif name == "reg_x0.1":
        w = replace(w, reg=0.1 * w.reg)
    contact = rc.energy.contact
    if name.startswith("reg_lp"):
        from htd_refine.optim.contact_trials import ContactTrials
        from htd_refine.optim.trials import with_changes

        contact = with_changes(contact, ContactTrials, reg_target_sigma=float(name[len("reg_lp"):]))
    elif name.startswith("reg_adapt"):
        from htd_refine.optim.contact_trials import ContactTrials
        from htd_refine.optim.trials import with_changes

        contact = with_changes(contact, ContactTrials, reg_adapt=name[len("reg_adapt_"):] or True)
    return seq, cues, replace(rc, energy=replace(rc.energy, weights=w, contact=contact))


def _swap_angles(seq, gt, joints, lowpass: bool):
    """``seq`` with its ``body_pose`` at ``joints`` (indices into body_pose's joints 1..) the GT's, or (``lowpass``)
    its own low-passed (Gaussian σ 2 frames, on continuous quaternions)."""
    from scipy.ndimage import gaussian_filter1d

    from htd_refine.bench.filters import smooth_rotvecs

    T = seq.body_pose.shape[0]
    pose = np.array(seq.body_pose, np.float64).reshape(T, -1, 3)
    if lowpass:
        pose[:, joints] = smooth_rotvecs(pose[:, joints], lambda x: gaussian_filter1d(x, 2.0, axis=0, mode="nearest"))
    else:
        pose[:, joints] = np.asarray(gt.body_pose, np.float64).reshape(T, -1, 3)[:, joints]
    return seq.replace(body_pose=pose.reshape(T, -1).astype(np.asarray(seq.body_pose).dtype))


def _lowpassed(seq, sigma: float):
    """``seq`` with θ, Γ, τ replaced by ``reg_lp``'s E_reg target (:func:`~htd_refine.optim.reg_target.lowpass_target`).
    """
    from htd_refine.optim.reg_target import PARAMS, lowpass_target

    t = lowpass_target({k: torch.as_tensor(np.asarray(getattr(seq, k), np.float64)) for k in PARAMS}, sigma)
    return seq.replace(**{k: t[k].numpy().astype(np.asarray(getattr(seq, k)).dtype) for k in PARAMS})


def _float_fields(model) -> tuple:
    """The model's top-level float fields (error sizes, low-pass widths, lag): all 0 is the GT itself (in its own
    camera; the camera source's errors stay)."""
    from dataclasses import fields

    return tuple(f.name for f in fields(model) if isinstance(getattr(model, f.name), float))


def _simulate_with(gt, scene, model, init, seed, ci, body, source):
    """:func:`simulate_init` with another error model (same random streams): ``simulate_init`` reads
    ``bench.simulate.MODELS`` at call time, so its entry is swapped for the call."""
    from htd_refine.bench import simulate as sim

    saved = sim.MODELS[init]
    sim.MODELS[init] = lambda **kw: model
    try:
        return simulate_init(gt, scene, init, seed, ci, body, source)
    finally:
        sim.MODELS[init] = saved


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/roots")
    ap.set_defaults(clips="0,1,2,3,4,5")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--json")
    a = ap.parse_args()
    torch.set_num_threads(1)
    names = a.variants.split(",")
    test, train = dev_pools(None, 6, 6, 240)
    cfg = BenchConfig(scenes=("static", "moving"), seed=a.seed, cues="sim")
    ranges = cue_ranges(train, cfg)
    body = SkeletonBody(family=test[0].family)
    rows = []
    print("clip init key variant | solve pops/1k | |v - v_GT| at GT-still (m/s) | share > 0.2 m/s")
    for ci in (int(c) for c in a.clips.split(",")):
        gt = test[ci]
        for key in a.keys.split(","):
            kind, source = key.split("/")
            scene = make_scene_for(gt, kind, a.seed, ci)
            for init in a.inits.split(","):
                seq0 = simulate_init(gt, scene, init, a.seed, ci, body, source)
                f = still_figures(fk(body, seq0)[1], gt.feet, gt.fps)
                rows.append({"clip": ci, "init": init, "key": key, "variant": "init", **f})
                print(f"{ci} {init:5s} {key:13s} {'(init)':14s} | {f['pops']:7.1f} | {f['err']:.4f} | "
                      f"{f['fast']:.3f}", flush=True)
                for name in names:
                    if name.startswith("target_lp"):  # no solve: the low-passed target's own figures
                        out = _lowpassed(seq0, float(name[len("target_lp"):]))
                    else:
                        seq, cues, rc = variant_inputs(name, gt, scene, init, a.seed, ci, body, source, cfg, ranges)
                        with torch.no_grad():
                            out = refine(seq, body, cues, rc).sequence
                    f = still_figures(fk(body, out)[1], gt.feet, gt.fps)
                    rows.append({"clip": ci, "init": init, "key": key, "variant": name, **f})
                    print(f"{ci} {init:5s} {key:13s} {name:14s} | {f['pops']:7.1f} | {f['err']:.4f} | "
                          f"{f['fast']:.3f}", flush=True)
    print("mean over the cases (init: the init's own; the rest: the solve, post-processing off)")
    for init in a.inits.split(","):
        for name in ("init", *names):
            r = [x for x in rows if x["variant"] == name and x["init"] == init]
            print(f"{init:5s} {name:14s} | pops {np.mean([x['pops'] for x in r]):7.1f} | err "
                  f"{np.nanmean([x['err'] for x in r]):.4f} | fast {np.nanmean([x['fast'] for x in r]):.3f} "
                  f"({len(r)} cases)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
