"""Feet on the real GVHMR demos (issue 21): pops, ground, drift, reprojection, amplitude, before/after.

No ground truth: the reference is GVHMR's own output (the init). A **pop** is a foot point (toe or
heel) faster than 0.2 m/s on a frame where the init's same point is slower than 0.1 m/s
(:func:`htd_refine.metrics.feet.pops`); the target is zero pop frames. Also printed: jitter,
reprojection against ViTPose (conf > 0.5), slow-foot drift (as ``benchmarks/gvhmr_real.py``),
penetration / contact height / skating against each motion's own ground (a robust fit to its feet at the
init's planted frames),
the ground the refinement found, and the wrists' / ankles' peak speed kept (% of the init's).

    python benchmarks/feet_real.py [--data DIR] [--solver lm|adam] [--before] [--json OUT] [--check]
                                   [--try LABEL:KEY=VALUE,KEY=VALUE ...] [--try-contact LABEL=SPEC ...]

``--before`` also runs the post-processing as before issue 21 (``release_speed=None, ground=None``) in
the same run. ``--check`` exits 1 if a refined row has a pop frame (a test-like gate). ``--try`` adds rows
with :class:`~htd_refine.optim.postproc.PostprocConfig` fields changed (e.g. ``--try s2:speed_sigma=2``; values
parsed as Python literals), checked like the default row.
"""
from __future__ import annotations

import argparse
import ast
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contact_energy import setting  # noqa: E402
from gvhmr_real import measure  # noqa: E402

from htd_refine.body import SkeletonBody, pose_sequence  # noqa: E402
from htd_refine.cues.predict import predict_cues  # noqa: E402
from htd_refine.data import data_dir, gvhmr_demo_outputs  # noqa: E402
from htd_refine.io.atomic import save_json  # noqa: E402
from htd_refine.io.readers import read_input  # noqa: E402
from htd_refine.metrics.feet import amplitude_kept, feet_metrics, fit_ground, pops  # noqa: E402
from htd_refine.optim import RefineConfig, SolverConfig, refine  # noqa: E402
from htd_refine.optim.postproc import PostprocConfig  # noqa: E402


def feet_of(body, seq):
    o = pose_sequence(body, seq)
    return o.joints.double().numpy(), o.feet.double().numpy()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(data_dir()))
    ap.add_argument("--solver", default="lm", choices=("adam", "lm"))
    ap.add_argument("--before", action="store_true", help="also run the post-processing as before issue 21")
    ap.add_argument("--json")
    ap.add_argument("--check", action="store_true", help="exit 1 if a refined row has a pop frame")
    ap.add_argument("--try", dest="tries", action="append", default=[], metavar="LABEL:KEY=VALUE,...",
                    help="also run PostprocConfig with these fields changed")
    ap.add_argument("--try-contact", dest="contact_tries", action="append", default=[], metavar="LABEL=SPEC",
                    help="also run with the LM energy's contact term set to SPEC (benchmarks/feet_contact_energy.py's "
                         "W_C:W_G:V0:H0[:SIGMA[:ERODE]] or off)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    demos = gvhmr_demo_outputs(args.data)
    if not demos:
        print(f"no GVHMR outputs under {args.data}/hmr_outputs: nothing to measure", file=sys.stderr)
        return 0
    variants = {"refined": (PostprocConfig(), None)}
    if args.before:
        variants = {"before #21": (PostprocConfig(release_speed=None, ground=None), None), **variants}
    for t in args.tries:
        label, _, kv = t.partition(":")
        pairs = (x.split("=", 1) for x in kv.split(","))
        variants[label] = (PostprocConfig(**{k: ast.literal_eval(v) for k, v in pairs}), None)
    for t in args.contact_tries:
        label, _, spec = t.partition("=")
        variants[label] = (PostprocConfig(), setting(spec))
    print(f"machine: {platform.machine()} {platform.processor() or ''}, torch {torch.__version__}, 1 thread, solver "
          f"{args.solver}, PVA-Net cues")
    head = (f"{'demo':<12}{'row':<12}{'jitter':>8}{'reproj':>8}{'drift':>7}{'pop fr':>7}{'pops/1k':>8}{'pen %':>7}"
            f"{'pen mm':>7}{'cont mm':>8}{'skate %':>8}{'wrist %':>8}{'ankle %':>8}{'s':>6}")
    print(head)
    results, bad = {}, 0
    for path in demos:
        seq = read_input(path)
        body = SkeletonBody(seq.family)
        cues = predict_cues(seq)
        j0, f0 = feet_of(body, seq)
        g0 = fit_ground(f0, seq.fps)
        name = path.parent.name
        results[name] = {"init_ground": g0.as_dict()}
        rows = {"init": (seq, 0.0, None)}
        for label, (ppc, contact) in variants.items():
            t0 = time.perf_counter()
            rc = RefineConfig(progress=False, solver=SolverConfig(method=args.solver), postproc_config=ppc)
            if contact is not None:
                rc = replace(rc, energy=replace(rc.energy, contact=contact))
            res = refine(seq, body, cues, rc)
            rows[label] = (res.sequence, time.perf_counter() - t0, res.contact.get("ground"))
        for label, (s, secs, ground) in rows.items():
            j, f = feet_of(body, s)
            m = measure(body, s)
            fm = feet_metrics(f, f0, None, seq.fps)  # its own ground at the init's planted frames
            per = pops(f, f0, seq.fps, per_frame=True)
            k = amplitude_kept(j, j0, seq.fps, (20, 21, 7, 8))
            row = {
                **m,
                **fm,
                "pop_frames": int((per > 0).sum()),
                "seconds": secs,
                "ground": ground,
                "wrist_speed_kept": float(np.mean(k["peak_speed"][:2])),
                "ankle_speed_kept": float(np.mean(k["peak_speed"][2:])),
            }
            results[name][label] = row
            if label not in ("init", "before #21") and row["pop_frames"]:
                bad += 1
            print(f"{name:<12}{label:<12}{m['jitter']:>8.2f}{m['reproj_px']:>8.2f}{m['slow_feet_mm_per_frame']:>7.2f}"
                  f"{row['pop_frames']:>7d}{fm['pops']:>8.1f}{fm['pen_freq']:>7.1f}{fm['pen_depth']:>7.2f}"
                  f"{fm['contact_height']:>8.2f}{fm['skate_ratio']:>8.1f}{row['wrist_speed_kept']:>8.1f}"
                  f"{row['ankle_speed_kept']:>8.1f}{secs:>6.1f}")
        g = rows["refined"][2] or {}
        print(
            f"{name}: init ground y = {g0.height:.3f} m (tilt {g0.tilt_deg():.1f} deg, {g0.points} planted points); "
            f"refined ground {g.get('method', '?')}: y = {g.get('height_m', float('nan')):.3f} m, used {g.get('used')}"
        )
    if args.json:
        save_json(args.json, results)
    return 1 if (args.check and bad) else 0


if __name__ == "__main__":
    sys.exit(main())
