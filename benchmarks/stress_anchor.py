"""Where the input cannot judge the layout or the start, is the init's own root path the safer answer? (issue 25)

    PYTHONPATH=src python benchmarks/stress_anchor.py --seed 0 --json an0.json
    python benchmarks/stress_anchor.py --rows an0.json an1.json ... [--summary [--scale-only]]
    python benchmarks/stress_anchor.py --rows an14.json --bench main_s14.json --path-pct 2 --margin 0 --out comp14.json

For every stress task (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``;
:func:`scale_candidates.stress_cases`): the default refinement (the bench's own run) and two candidates made from
it with no extra solve, the refined pose on the init's root path:

* ``anchor_w``: the refined motion with its world root translation replaced by the init's, shifted by the mean
  world difference (a constant world offset: the init's path shape and length, the refined body);
* ``anchor_c``: the same with the shift constant in *camera* space (the robust start's model, ``R_tᵀ δ``).

Of each: WA-MPJPE / RTE (mm, %) and what the input can judge (reprojection px, planted feet's world speed m/s).
Input-side signals per task: how far the refined root path left the init's (``path_dev``: the rigidly aligned
mean distance, % of the init's path length; ``len_ratio``: path lengths), the scale evidence (keypoint size
``k``, image motion ``sigma`` and its relative error, the velocity estimate), the flags (declined, opposite,
metric), the start (applied, its mean move, the init's centroid misfit in box heights), the post-solve checks'
slides, and the guard's status; and both runs a post-solve check compared (``pre_check_*`` / ``alt_check_*``, captured
without an extra solve). ``--rows``: print the rows and (``--summary``) what the "uncertain" mark flags and what the
nearer-the-init switch (:func:`htd_refine.optim.guard_uncertain.nearer_input`) would do to the clips over a limit,
per threshold; ``--bench``: a bench JSON composed with that switch. A diagnosis tool: it does not change what
``refine`` does (docs/benchmark.md, ninth pass).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_cases, stress_config, stress_pools, wa_rte  # noqa: E402
from stress_skate_compose import compose_files, load_rows, over  # noqa: E402
from stress_skate_solve import camera_travel  # noqa: E402


def _root_path(body, seq) -> np.ndarray:
    from htd_refine.bench.methods import fk

    return fk(body, seq)[0][:, 0]


def path_deviation(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(mean distance of path ``a`` rigidly aligned onto ``b``, % of ``b``'s length; length(a) / length(b)).
    a, b (T,3) m, world."""
    from htd_refine.metrics.motion import align

    la = float(np.linalg.norm(np.diff(a, axis=0), axis=-1).sum())
    lb = float(np.linalg.norm(np.diff(b, axis=0), axis=-1).sum())
    if not lb > 0:
        return float("nan"), float("nan")
    d = np.linalg.norm(align(a, b, with_scale=False) - b, axis=-1).mean()
    return float(d / lb * 100.0), la / lb


def anchored(init_seq, res_seq, camera: bool):
    """The refined sequence on the init's root path (module docstring): ``camera`` keeps the mean camera-space shift
    (world ``R_tᵀ δ``), else the mean world shift."""
    ti = np.asarray(init_seq.transl, np.float64)
    tr = np.asarray(res_seq.transl, np.float64)
    R = np.asarray(res_seq.R_w2c, np.float64)
    if camera:
        dc = np.einsum("tij,tj->ti", R, tr - ti).mean(0)  # camera-space shift per frame, averaged
        t = ti + np.einsum("tji,j->ti", R, dc)
    else:
        t = ti + (tr - ti).mean(0)
    return res_seq.replace(transl=t.astype(np.asarray(res_seq.transl).dtype))


def judged(seq, body, cues) -> dict:
    from htd_refine.optim.guard import figures
    from htd_refine.optim.scale_skate import sequence_feet_speed

    f = figures(seq, body, cues)
    return {"reproj": f.get("reprojection_px_mean"), "vel": f.get("velocity_residual_mps"),
            "skate": sequence_feet_speed(body, seq)}


def _signals(res, seq_init, body) -> dict:
    info = res.scale_info or {}
    ev = info.get("evidence") or {}
    fit = ev.get("motion_fit") or {}
    g = res.guard or {}
    sc, dc = g.get("scale_check") or {}, g.get("declined_check") or {}
    st = res.start or {}
    return {"s": float(res.scale), "method": info.get("method", ""), "reason": str(info.get("reason", ""))[:160],
            "k": ev.get("keypoint_size_scale"), "sigma": fit.get("sigma"),
            "sigma_se": (fit.get("se") / fit["sigma"]) if fit.get("sigma") and fit.get("se") is not None else None,
            "vel_scale": ev.get("velocity_scale"),
            "flags": [f for f in ("motion_metric", "motion_opposite", "motion_overshoot", "motion_sigma_overshoot",
                                  "velocity_contradicts") if ev.get(f)],
            "start": bool(st.get("applied")),
            "start_move_m": float(np.linalg.norm(st.get("offset_mean_m") or [0, 0, 0])),
            "start_misfit_rel": st.get("misfit_rel"), "status": g.get("status", "off"),
            "scale_check": {k: v for k, v in sc.items() if isinstance(v, (int, float, bool, str))},
            "declined_check": {k: v for k, v in dc.items() if isinstance(v, (int, float, bool, str))}}


def capture_alternatives(into: list) -> None:
    """Fill ``into`` with ``(check, first run's sequence, alternative's sequence)`` each time a post-solve check
    (:mod:`htd_refine.optim.scale_check`, :mod:`~htd_refine.optim.scale_declined`) compares two runs: their
    :func:`~htd_refine.optim.guard_uncertain.path_disagreement_pct` is wrapped (same values), no extra solve."""
    import htd_refine.optim.guard_uncertain as gu

    orig = gu.path_disagreement_pct

    def wrapped(body, a, b):
        into.append((sys._getframe(1).f_code.co_name, a, b))
        return orig(body, a, b)

    gu.path_disagreement_pct = wrapped


ALTS: list = []


def row_for(seed, gt, kind, scene, source, init, seq, cues, body, cfg) -> dict:
    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine

    g = _gt_dict(gt, scene)
    ALTS.clear()
    res = refine(seq, body, cues, cfg)
    iw, ir = wa_rte(body, seq, g, gt.fps)
    runs = {"default": res.sequence, "anchor_w": anchored(seq, res.sequence, False),
            "anchor_c": anchored(seq, res.sequence, True)}
    for check, first, alt in ALTS:  # both runs each check compared (one of them is the default's)
        runs.setdefault("pre_" + check, first)
        runs.setdefault("alt_" + check, alt)
    p0 = _root_path(body, seq)
    r = {"seed": seed, "clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw, "init_rte": ir,
         "right": 1.0 / float(seq.meta.get("camera_scale", 1.0)), "camera_travel_m": camera_travel(seq),
         "init_judged": judged(seq, body, cues), **_signals(res, seq, body)}
    for name, s in runs.items():
        wa, rte = wa_rte(body, s, g, gt.fps)
        dev, lr = path_deviation(_root_path(body, s), p0)
        r[name] = {"wa": wa, "rte": rte, "path_dev": dev, "len_ratio": lr, **judged(s, body, cues)}
    return r


def line(r) -> str:
    iw, ir = r["init_wa"], r["init_rte"]
    d, a = r["default"], r["anchor_c"]
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:14]:14s} right {r['right']:.2f} "
            f"s {r['s']:.2f} start {int(r['start'])} {r['start_move_m']:.2f}m | WA x{d['wa'] / iw:.2f} "
            f"RTE x{d['rte'] / ir:.2f} (init {ir:.1f} %) | anchor_c WA x{a['wa'] / iw:.2f} RTE x{a['rte'] / ir:.2f} "
            f"| anchor_w WA x{r['anchor_w']['wa'] / iw:.2f} RTE x{r['anchor_w']['rte'] / ir:.2f} | dev "
            f"{d['path_dev']:.1f} % len x{d['len_ratio']:.2f} | reproj {r['init_judged']['reproj']:.1f} -> "
            f"{d['reproj']:.1f} / {a['reproj']:.1f} | skate {d['skate']:.3f} / {a['skate']:.3f} "
            f"{','.join(r['flags'])}")


#: per check: (the row's key of its info, the two runs' keys, the info's slide of the first run, of the other)
CHECKS = (("scale_check", "check_scale", "feet_speed_scaled_mps", "feet_speed_unscaled_mps"),
          ("declined_check", "check_declined", "feet_speed_default_mps", "feet_speed_uncalibrated_mps"))


def pair(r, only=None):
    """(kept run, other run, path disagreement %, other's slide / kept's) of the first check of a row that compared
    two runs by the planted feet (``only``: that check's info key), or None."""
    for key, fn, first, other in CHECKS:
        if only is not None and key != only:
            continue
        info = r.get(key) or {}
        a, b = r.get("pre_" + fn), r.get("alt_" + fn)
        v1, v2, p = info.get(first), info.get(other), info.get("path_disagreement_pct")
        if a is None or b is None or v1 is None or v2 is None or p is None:
            continue
        kept = info.get("kept", True)
        k, o = (a, b) if kept else (b, a)
        vk, vo = (v1, v2) if kept else (v2, v1)
        return k, o, p, (vo / vk if vk > 0 else float("nan"))
    return None


def summary(rows, path_pcts=(2.0, 2.5, 3.0, 4.0, 6.0), margins=(0.0, 0.05, 0.1, 0.25), scale_only=False) -> str:
    """Per (path disagreement, slide margin): how many runs the "uncertain" mark flags (over a limit / within), and
    what keeping the flagged pair's run nearer the init's root path (smaller ``path_dev``) would do: runs switched
    (better / worse by WA-MPJPE), clips over a limit, pooled WA-MPJPE over every row. The anchored candidates for
    contrast: clips over a limit and pooled WA-MPJPE if they were always kept. ``scale_only``: the switch in the scale
    check only (where :func:`~htd_refine.optim.guard_uncertain.nearer_input` runs)."""
    n = len(rows)
    over0 = sum(over(r, r["default"]) for r in rows)
    wa0 = sum(r["default"]["wa"] for r in rows) / max(n, 1)
    out = [f"{n} tasks; default: {over0} over a limit, pooled WA-MPJPE {wa0:.2f} mm"]
    for name in ("anchor_w", "anchor_c"):
        out.append(f"always {name}: {sum(over(r, r[name]) for r in rows)} over a limit, pooled WA-MPJPE "
                   f"{sum(r[name]['wa'] for r in rows) / max(n, 1):.2f} mm")
    pairs = [(r, pair(r)) for r in rows]
    pairs = [(r, q) for r, q in pairs if q is not None]
    out.append(f"{len(pairs)} tasks with two runs judged by the feet, {sum(over(r, r['default']) for r, _ in pairs)} "
               "of them over a limit")
    for pp in path_pcts:
        for m in margins:
            flagged = [(r, q) for r, q in pairs if q[2] > pp and 1.0 / (1.0 + m) < q[3] < 1.0 + m]
            fo = sum(over(r, r["default"]) for r, _ in flagged)
            sw = [(r, q) for r, q in pairs if q[2] > pp and q[3] < 1.0 + m and q[1]["path_dev"] < q[0]["path_dev"]
                  and (not scale_only or r.get("scale_check"))]
            better = sum(q[1]["wa"] < q[0]["wa"] for _, q in sw)
            o1 = over0 - sum(over(r, q[0]) for r, q in sw) + sum(over(r, q[1]) for r, q in sw)
            wa1 = wa0 + sum(q[1]["wa"] - q[0]["wa"] for _, q in sw) / max(n, 1)
            fo2 = sum(over(r, q[1] if nearer_switch(r, 2.0, 0.0) else r["default"]) for r, q in flagged)
            out.append(f"path > {pp:.1f} %, slide ratio < {1 + m:.2f}: flagged {len(flagged)} ({fo} over a limit, "
                       f"{len(flagged) - fo} within; {fo2} over after the 2 % / 1.00 switch) | nearer-the-init "
                       f"switch: {len(sw)} ({better} better, "
                       f"{len(sw) - better} worse), over a limit {over0} -> {o1}, pooled WA-MPJPE {wa1:.2f} mm")
    return "\n".join(out)


def nearer_switch(r, path_pct: float, margin: float, only="scale_check") -> bool:
    """Whether the nearer-the-init rule switches a row to its pair's other run (:func:`summary`; what
    :func:`htd_refine.optim.guard_uncertain.nearer_input` does in the scale check, ``only``)."""
    q = pair(r, only)
    return q is not None and q[2] > path_pct and q[3] < 1.0 + margin and q[1]["path_dev"] < q[0]["path_dev"]


def compose(bench: dict, rows: list, path_pct: float, margin: float) -> tuple[dict, list]:
    """(a stress bench JSON with the nearer-the-init rule's run where it switches, the rows it switched), from runs
    already made (the default run is the bench's own, the other what a post-solve check solved)."""
    from stress_skate_compose import compose_runs

    for r in rows:
        q = pair(r)
        if q is not None:
            r["_other"] = q[1]
    return compose_runs(bench, rows, lambda r: nearer_switch(r, path_pct, margin), "_other",
                        "the post-solve check's other run: nearer the init's root path where the feet barely chose "
                        "(composed)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+", help="JSONs of earlier runs: print them and stop")
    ap.add_argument("--summary", action="store_true", help="with --rows: the sweep of summary()")
    ap.add_argument("--bench", help="with one --rows JSON, --path-pct, --margin and --out: the bench JSON of the same "
                    "seed composed with the nearer-the-init rule")
    ap.add_argument("--scale-only", action="store_true", help="--summary: the switch in the scale check only")
    ap.add_argument("--path-pct", type=float)
    ap.add_argument("--margin", type=float)
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    if a.bench:
        return compose_files(a.bench, a.rows[0], a.out, compose, a.path_pct, a.margin, line=line)
    if a.rows:
        rows = load_rows(a.rows)
        print(summary(rows, scale_only=a.scale_only) if a.summary else "\n".join(line(r) for r in rows))
        return 0
    import torch

    torch.set_num_threads(1)
    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    capture_alternatives(ALTS)
    rows = []
    for _, gt, kind, scene, source, init, seq, cues, body in stress_cases(a.seed, pools):
        r = row_for(a.seed, gt, kind, scene, source, init, seq, cues, body, cfg)
        rows.append(r)
        print(line(r), flush=True)
    print(f"{len(rows)} tasks")
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
