"""`htd-refine bench`'s tasks one at a time, each written when done (issue 21, round 5): held-out runs that a loaded
machine may cut short still leave every finished (clip, scene, camera source, init), and several processes share
one queue.

Run: the tasks of ``--seeds`` × the dev pool (``--max-clips 6 --train-clips 6 --max-frames 240``, as the bench
commands of docs/benchmark.md) × static/moving × ``--sources`` × TRAM-/GVHMR-like, in the order clip, source, seed,
scene, init (so a cut run has whole clips of every cell first); each process claims a task by creating
``OUT/claims/<task>`` (``O_EXCL``), runs :func:`htd_refine.bench.task.run_task` (the bench's own code: same draws,
same metrics) and appends ``{"seed", "clip", "scene", "camera_source", "init", "metrics", "seconds"}`` to
``OUT/s<seed>.jsonl``.

Compare: ``--compare OUT --before A_s2.json A_s3.json`` (or ``--before DIR``, another run's ``--out``) prints, per
(init, scene/source), the mean over the clips done
(both seeds) of the ``--before-method`` row of the bench JSONs' ``per_clip`` records on the same tasks → the runs'
``--method`` row, and per metric the number of tasks worse / better by more than ``--tol``.

    python benchmarks/feet_heldout.py --out DIR [--seeds 2,3] [--sources roots,exact,slam]
                                      [--methods init,htd_contact_energy] [--contact-spec SPEC]
                                      [--postproc-spec FIELD=VALUE,...] [--inits tram,gvhmr]
    python benchmarks/feet_heldout.py --compare DIR --before s2.json s3.json [--before-method htd_refine]
                                      [--method htd_contact_energy] [--columns pops,fs,...]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict

import numpy as np

COLUMNS = "pops,fs,pen_depth,contact_height,mpjae,wa_mpjpe,pa_mpjpe,jitter,ankle_speed_kept"


def run(a) -> int:
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_tasks
    from htd_refine.bench.task import run_task
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools

    torch.set_num_threads(1)
    if a.contact_spec:
        _contact_spec(a.contact_spec)
    if a.postproc_spec:
        _postproc_spec(a.postproc_spec)
    seen = _record_contact()
    os.makedirs(os.path.join(a.out, "claims"), exist_ok=True)
    test, train = dev_pools(None, 6, 6, 240)
    body = SkeletonBody(family=test[0].family)
    queue = []
    for seed in (int(s) for s in a.seeds.split(",")):
        cfg = BenchConfig(scenes=("static", "moving"), camera_sources=tuple(a.sources.split(",")),
                          inits=tuple(a.inits.split(",")), methods=tuple(a.methods.split(",")), ablation_inits=None,
                          ablation_scenes=None, seed=seed, solver="lm", max_frames=240, progress=False)
        ranges = cue_ranges(train, cfg)
        queue += [(seed, t) for t in make_tasks(test, cfg, {}, ranges, body, False)]
    src = a.sources.split(",")
    queue.sort(key=lambda st: (st[1].clip, src.index(st[1].source), st[0], st[1].scene != "static",
                               st[1].init != "tram"))
    for seed, t in queue:
        name = f"s{seed}_{t.clip}_{t.scene}_{t.source}_{t.init}"
        try:
            os.close(os.open(os.path.join(a.out, "claims", name), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        t0 = time.perf_counter()
        seen.clear()
        with torch.no_grad():
            r = run_task(t)
        rec = {"seed": seed, "clip": t.gt.name, "clip_index": t.clip, "scene": t.scene, "camera_source": t.source,
               "init": t.init, "metrics": r.metrics, "seconds": r.seconds, "load": os.getloadavg()[0],
               "contact": seen[-1] if seen else None, "contact_calls": len(seen),
               "ground_left_out": sum("ground_min_planted" in (c["why"] or "") for c in seen)}
        with open(os.path.join(a.out, f"s{seed}.jsonl"), "a") as f:
            f.write(json.dumps(rec) + "\n")
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


def _contact_spec(spec: str) -> None:
    """The ``htd_contact_energy`` row refines with the contact setting ``spec`` (``feet_contact_energy.py``'s
    syntax, e.g. ``on@refit_tilt_clamp_deg=3.0``) instead of ``ContactEnergyConfig.on()`` (round 7: a candidate
    held out on the bench's own tasks and metrics)."""
    from dataclasses import replace
    from pathlib import Path

    from htd_refine.bench import methods

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from feet_contact_energy import setting

    cfg = setting(spec)
    m = methods.METHOD["htd_contact_energy"]
    methods.METHOD["htd_contact_energy"] = replace(
        m, configure=lambda c: replace(c, energy=replace(c.energy, contact=cfg)))


def _postproc_spec(spec: str) -> None:
    """The ``htd_refine`` row refines with :class:`~htd_refine.optim.postproc.PostprocConfig` fields changed
    (``FIELD=VALUE[,FIELD=VALUE]``, values as Python literals; round 9: ``release_accel=3.0`` held out against
    another run's ``htd_refine`` row)."""
    import ast
    from dataclasses import replace

    from htd_refine.bench import methods
    from htd_refine.optim.postproc_trials import with_changes

    kw = {k: ast.literal_eval(v) for k, v in (o.split("=", 1) for o in spec.split(","))}
    m = methods.METHOD["htd_refine"]
    methods.METHOD["htd_refine"] = replace(
        m, configure=lambda c: replace(c, postproc_config=with_changes(c.postproc_config, **kw)))


def _record_contact() -> list:
    """The term's ground info of each task's refines (round 8b: on which tasks ``ground_min_planted`` drops the
    ground part; a task may refine more than once): ``energy_contact.contact_probability`` wrapped, its info's
    summary appended to the returned list."""
    from htd_refine.optim import energy_contact as ec

    seen, inner = [], ec.contact_probability

    def wrapped(*args, **kw):
        p, ground, info = inner(*args, **kw)
        seen.append({"used": bool(info.get("used")), "why": info.get("why"), "points": info.get("points"),
                     "rms_m": info.get("rms_m"), "planted_foot_frames": info.get("planted_foot_frames"),
                     "mean_p": float(p.mean())})
        return p, ground, info

    ec.contact_probability = wrapped
    return seen


def _key(rec, seed) -> tuple:
    return (seed, rec["clip"], rec["scene"], rec["camera_source"], rec["init"])


def runs(folder: str) -> dict:
    """{task key: metrics} of a ``--out`` folder's ``s<seed>.jsonl`` records."""
    out = {}
    for name in sorted(os.listdir(folder)):
        if name.endswith(".jsonl"):
            with open(os.path.join(folder, name)) as f:
                for line in f:
                    rec = json.loads(line)
                    out[_key(rec, rec["seed"])] = rec["metrics"]
    return out


def compare(a) -> int:
    before = {}
    for p in a.before:
        if os.path.isdir(p):  # another run's --out folder (round 6: both rows from this script)
            before.update(runs(p))
            continue
        with open(p) as f:
            d = json.load(f)
        for rec in d["_meta"]["per_clip"]:
            before[_key(rec, d["_meta"]["seed"])] = rec["metrics"]
    after = runs(a.compare)
    cols = a.columns.split(",")
    cells = defaultdict(list)
    for k, m in after.items():
        b = before.get(k, {}).get(a.before_method)
        if b is not None and a.method in m:
            cells[(k[4], f"{k[2]}/{k[3]}")].append((k[0], b, m[a.method]))
    print(f"{a.before_method} -> {a.method}; mean over the tasks done; (worse/better tasks beyond {a.tol} "
          "relative, ankle_speed_kept by |100 - x|); **bold**: worse beyond seed noise (the larger |seed A - seed B| "
          "of the two rows' cell means on these tasks, at least 0.05)")
    print("| init | scene/source | tasks (seeds) | " + " | ".join(cols) + " | worse |")
    print("|---|---|---|" + "---|" * (len(cols) + 1))
    for (init, key), rows in sorted(cells.items(), key=lambda kv: (kv[0][0] != "tram", kv[0][1])):
        seeds = sorted({r[0] for r in rows})
        out, worse_cols = [], []
        for c in cols:
            bv = np.array([r[1][c] for r in rows], float)
            av = np.array([r[2][c] for r in rows], float)
            bad = (np.abs(100 - bv) if c.endswith("_kept") else bv)
            new = (np.abs(100 - av) if c.endswith("_kept") else av)
            worse = int(np.sum(new > bad * (1 + a.tol) + 1e-9))
            better = int(np.sum(new < bad * (1 - a.tol) - 1e-9))
            cell = f"{np.nanmean(bv):.2f} → {np.nanmean(av):.2f} ({worse}/{better})"
            if _beyond_noise(rows, c, bad, new):
                cell, _ = f"**{cell}**", worse_cols.append(c)
            out.append(cell)
        print(f"| {init} | {key} | {len(rows)} ({','.join(map(str, seeds))}) | " + " | ".join(out)
              + f" | {', '.join(worse_cols) or 'none'} |")
    return 0


def _beyond_noise(rows, c, bad: np.ndarray, new: np.ndarray) -> bool:
    """Worse on the mean by more than the seed noise: the larger |seed A − seed B| (the run's first two seeds) of the
    two rows' cell means (tasks of both seeds only; at least 0.05); one seed only: never (no noise to judge by)."""
    seed = np.array([r[0] for r in rows])
    if len(set(seed.tolist())) < 2:
        return False
    s0, s1 = sorted(set(seed.tolist()))[:2]
    noise = max(abs(np.nanmean(bad[seed == s0]) - np.nanmean(bad[seed == s1])),
                abs(np.nanmean(new[seed == s0]) - np.nanmean(new[seed == s1])), 0.05)
    return float(np.nanmean(new) - np.nanmean(bad)) > noise


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out")
    ap.add_argument("--seeds", default="2,3")
    ap.add_argument("--sources", default="roots,exact,slam")
    ap.add_argument("--methods", default="init,htd_contact_energy")
    ap.add_argument("--inits", default="tram,gvhmr")
    ap.add_argument("--contact-spec", help="the htd_contact_energy row's contact setting (default: on())")
    ap.add_argument("--postproc-spec", help="the htd_refine row's PostprocConfig changes, FIELD=VALUE[,...]")
    ap.add_argument("--compare")
    ap.add_argument("--before", nargs="*", default=[])
    ap.add_argument("--before-method", default="htd_refine")
    ap.add_argument("--method", default="htd_contact_energy")
    ap.add_argument("--columns", default=COLUMNS)
    ap.add_argument("--tol", type=float, default=0.02)
    a = ap.parse_args()
    if a.compare:
        return compare(a)
    if not a.out:
        ap.error("--out or --compare")
    return run(a)


if __name__ == "__main__":
    sys.exit(main())
