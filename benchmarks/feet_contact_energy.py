"""The soft contact term of the LM energy (issue 21, round 3) on a few dev-pool clips: settings side by side.

For each (clip, init, scene/source) of ``htd-refine bench``'s simulation (same seeds, cues and inits), refine with
each setting and print the feet and accuracy figures against the GT: pops (per 1,000 frames), FS (mm),
penetration depth and contact height (mm), MPJAE (m/s²), WA-MPJPE and PA-MPJPE (mm), jitter, and the refine time (s)
and the LM's accepted steps (pass 1 + pass 2 with ``ground_refit``), its final energy and solve seconds.
A setting is ``W_C:W_G:V0:H0[:SIGMA[:ERODE[:LATERAL]]][@FIELD=VALUE...]``
(:class:`~htd_refine.optim.energy_contact.ContactEnergyConfig`
weight, ground_weight, speed, height, robust_speed or ``none``,
erode, lateral), ``on`` (:meth:`ContactEnergyConfig.on`)
or ``off`` (the default: the energy before this round).

    python benchmarks/feet_contact_energy.py [--clips 0,1] [--inits tram,gvhmr] [--keys moving/exact,static/roots]
        [--seed 0] [--settings off,10:1e4:0.15:0.04]
    python benchmarks/feet_contact_energy.py --speed 1000 [--settings off,on]

``--speed N``: the solve time (``RefineResult.timings_s["optim_s"]``, LM) and the whole refine of an N-frame
synthetic walk (tests/helpers/walks.py, HMR-like noise, exact cues, a moving camera) with each setting, twice each,
interleaved; the minimum is printed, with the machine's 1-minute load.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from htd_refine.bench.feet import feet_per_frame
from htd_refine.bench.methods import fk, pred_dict
from htd_refine.bench.task import _gt_dict
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import evaluate_motion
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.energy_contact import ContactEnergyConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contacts_diag import dev_case_arguments, dev_cases  # noqa: E402

COLS = ("pops", "fs", "pen_depth", "contact_height", "mpjae", "wa_mpjpe", "pa_mpjpe", "jitter")


def setting(spec: str) -> ContactEnergyConfig:
    """A setting of the module docstring, optionally followed by ``@FIELD=VALUE`` overrides of
    :class:`ContactEnergyConfig` fields (e.g. ``on@evidence=3``; values as Python literals) or of the rejected
    opt-ins of :class:`~htd_refine.optim.contact_trials.ContactTrials` (e.g. ``on@refit_max_rms=0.03``)."""
    import ast

    from htd_refine.optim.contact_trials import ContactTrials
    from htd_refine.optim.trials import with_changes

    base, *over = spec.split("@")
    kw = {k: ast.literal_eval(v) for k, v in (o.split("=", 1) for o in over)}
    # a rejected opt-in (optim/contact_trials.py) makes it a ContactTrials: the docs' negatives
    return with_changes(_base_setting(base), ContactTrials, **kw)


def _base_setting(spec: str) -> ContactEnergyConfig:
    if spec == "off":
        return ContactEnergyConfig.off()
    if spec == "on":
        return ContactEnergyConfig.on()
    f = spec.split(":")
    w, wg, v0, h0 = (float(s) for s in f[:4])
    robust = ContactEnergyConfig.robust_speed if len(f) < 5 else (None if f[4] == "none" else float(f[4]))
    erode = ContactEnergyConfig.erode if len(f) < 6 else int(f[5])
    lateral = ContactEnergyConfig.lateral if len(f) < 7 else float(f[6])
    return ContactEnergyConfig(weight=w, ground_weight=wg, speed=v0, height=h0, robust_speed=robust, erode=erode,
                               lateral=lateral)


def _steps(res) -> str:
    """The LM's accepted steps (pass 1 + pass 2 with the ground refit) and the final energy of the last solve."""
    cr = res.solver.get("contact_refit") or {}
    n = f"{cr.get('pass1_iters')}+{cr.get('pass2_iters')}" if cr else f"{res.iters}"
    fit = ""
    if cr.get("refit"):
        fit = f", refit rms {1000 * cr['rms_m']:.0f} mm tilt {cr['tilt_deg']:.1f}" + (" dropped" if cr.get(
            "ground_dropped") else "")
    solve = res.timings_s.get("optim_s", 0.0)
    return f"({n} LM steps, E {float(res.history['total'][-1]):.2f}, solve {solve:.1f} s{fit})"


def speed(T: int, specs) -> int:
    import os

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.helpers.walks import exact_cues, make_walk

    body = SkeletonBody("smpl")
    clean = make_walk(T)
    cues = exact_cues(body, clean)
    seq = make_walk(T, pose_noise=0.03, orient_noise=0.02, root_noise=0.015)
    best: dict = {}
    for _ in range(2):
        for spec in specs:
            rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
            rc = replace(rc, energy=replace(rc.energy, contact=setting(spec)))
            t0 = time.perf_counter()
            r = refine(seq, body, cues, rc)
            wall = time.perf_counter() - t0
            solve = r.timings_s.get("optim_s", float("nan"))
            b = best.setdefault(spec, [float("inf"), float("inf"), r.iters])
            b[0], b[1] = min(b[0], solve), min(b[1], wall)
    load = os.getloadavg()[0]
    for spec, (solve, wall, iters) in best.items():
        print(f"{T} frames, contact {spec}: solve {solve:.2f} s, refine {wall:.2f} s, {iters} LM steps "
              f"(load {load:.1f})")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, "moving/exact,static/roots")
    ap.add_argument("--settings", default="off,10:1e4:0.15:0.04")
    ap.add_argument("--speed", type=int, metavar="FRAMES")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.speed:
        return speed(a.speed, a.settings.split(","))
    specs = a.settings.split(",")
    sums = {s: {k: [] for k in COLS} for s in specs}
    print("clip init key setting | " + " ".join(f"{c:>8s}" for c in COLS) + " | s")
    for ci, init, key, gt, scene, seq, cues, body in dev_cases(a):
        for spec in specs:
            rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
            rc = replace(rc, energy=replace(rc.energy, contact=setting(spec)))
            t0 = time.perf_counter()
            res = refine(seq, body, cues, rc)
            dt, out = time.perf_counter() - t0, res.sequence
            pred = pred_dict(*fk(body, out), out)
            ev = evaluate_motion(pred, _gt_dict(gt, scene), fps=gt.fps)
            ft = feet_per_frame(pred["joints_world"], pred["feet_world"], gt)
            row = {**{k: float(np.nanmean(ev.per_frame[k])) for k in ("fs", "mpjae", "wa_mpjpe", "pa_mpjpe", "jitter")},
                   **{k: float(np.nanmean(ft[k])) for k in ("pops", "pen_depth", "contact_height")}}
            for k in COLS:
                sums[spec][k].append(row[k])
            print(f"{ci} {init:5s} {key:13s} {spec:22s} | " + " ".join(f"{row[c]:8.2f}" for c in COLS)
                  + f" | {dt:5.1f} " + _steps(res), flush=True)
    print("mean")
    for spec in specs:
        print(f"{spec:22s} | " + " ".join(f"{np.mean(sums[spec][c]):8.2f}" for c in COLS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
