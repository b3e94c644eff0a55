"""The issue's shape check as it is written (issue 24), one row per (camera source x ground known x height given).

    PYTHONPATH=src python benchmarks/shape_estimate.py --table --seeds 0,1,2 [--sources roots,exact,slam]
        [--wa-clips 1] [--json T.json]

"inputs whose subject is x0.9 and x1.1 the mean stature end with bone lengths within 3 % of the truth and WA-MPJPE
no worse than with the true shape by more than 5 %". Each task is an input of the dev pool (4 clips x 2 scenes x
TRAM-/GVHMR-like inits, per seed, per stature x0.9 / x1.1) whose SMPL-X coefficients the open body cannot use, so
``refine``'s own call :func:`htd_refine.optim.shape.shape_for_input` estimates the shape; "ground known" passes the
ground a user would give (``refine --ground y=H``: a level plane through the true planted feet), "height given" the
subject's true standing height (``refine --height M``). A camera recovered from the roots gives the floor nothing to
measure (the row says so and repeats the unknown-ground row). Printed per row: the worst task's mean bone-length
error for x0.9 and x1.1 (and the mean over tasks), and, on the first ``--wa-clips`` clips (0: not run), WA-MPJPE
refined with the estimate over WA-MPJPE refined with the true shape, both with the row's ground (LM, pooled as the
benchmark pools it). ``pass``: every task within 3 % and both ratios at most 1.05.
"""
from __future__ import annotations

import numpy as np

SOURCES = ("roots", "exact", "slam")
UNUSABLE = np.zeros(10, np.float32)  # an HMR's SMPL-X coefficients: the open body (6) cannot use them


def _tasks(test, train, source: str, seed: int, statures, body, se):
    """Every task of one camera source and seed: (stature, clip index, gt, scene, init, cues, true betas)."""
    import torch

    from htd_refine.bench.runner import BenchConfig, cue_ranges, make_cues, make_scene_for, simulate_init

    cfg = BenchConfig(scenes=["static", "moving"], inits=["tram", "gvhmr"], seed=seed, cues="sim", progress=False)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg) if train else None
    for f in statures:
        b_true = se.stature_betas(body, f)
        for ci, gt0 in enumerate(test):
            gt = se.reshape_gt(gt0, body, b_true)
            for kind in cfg.scenes:
                scene = make_scene_for(gt, kind, seed, ci)
                for init in cfg.inits:
                    init_seq = simulate_init(gt, scene, init, seed, ci, body, source=source)
                    cues = make_cues(gt, scene, init_seq, cfg, ci, ranges)
                    s_in = init_seq.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf, betas=UNUSABLE)
                    yield dict(f=f, ci=ci, gt=gt, scene=scene, init=init, s_in=s_in, cues=cues, b_true=b_true,
                               clip=gt.name, kind=kind)


def _wa(body, t, betas, ground, se):
    """WA-MPJPE (per frame) refined with ``betas`` and the row's ground (None: the default auto ground)."""
    from htd_refine.bench.runner import _fk, _gt_dict, _pred
    from htd_refine.metrics import evaluate_motion
    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim.postproc import PostprocConfig

    cfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False,
                       **({} if ground is None else {"postproc_config": PostprocConfig(ground=ground)}))
    res = refine(t["s_in"].replace(betas=betas), body, t["cues"], cfg)
    j, ft = _fk(body, res.sequence)
    ev = evaluate_motion(_pred(j, ft, res.sequence), _gt_dict(t["gt"], t["scene"]), fps=t["gt"].fps)
    return np.asarray(ev.per_frame["wa_mpjpe"], np.float64)


def run_table(a, test, train, body, se) -> dict:
    """The table's rows (module docstring); ``a``: the parsed options of benchmarks/shape_estimate.py."""
    from htd_refine.optim.camera import FROM_ROOTS, camera_source
    from htd_refine.optim.shape import shape_for_input
    from htd_refine.optim.shape_height import standing_height

    statures = [float(x) for x in a.statures.split(",")]
    par = {"on": True, "off": False}.get(getattr(a, "parallax", None))  # None: shape_for_input's default
    rows: dict = {}
    for source in a.sources.split(","):
        for seed in [int(s) for s in a.seeds.split(",")]:
            for t in _tasks(test, train, source, seed, statures, body, se):
                L_true = se.bone_lengths(body, t["b_true"])
                fy = se.floor_height("gt", t["gt"], t["s_in"], body)
                h = standing_height(body, t["b_true"])
                roots = camera_source(t["s_in"]) == FROM_ROOTS
                done, true_wa = {}, {}  # the true shape's WA-MPJPE depends on the ground only
                for known in (False, True):
                    for given in (False, True):
                        key = (source, known, given)
                        if known and (roots or given):  # the ground gives the estimate nothing there: a roots
                            est = done[(False, given)]   # camera moves with the init's depth; a height fixes the size
                        else:
                            est, _ = shape_for_input(t["s_in"], body, height=h if given else None,
                                                     ground=fy if known else None, parallax=par)
                        done[(known, given)] = est
                        err = float(np.abs(se.bone_lengths(body, est.betas) / L_true - 1).mean())
                        r = rows.setdefault(key, {"err": {}, "wa": {}})
                        r["err"].setdefault(t["f"], []).append(err)
                        if t["ci"] < a.wa_clips:
                            g = fy if known else None
                            wa = r["wa"].setdefault(t["f"], {"true": [], "est": []})
                            if known not in true_wa:
                                true_wa[known] = _wa(body, t, t["b_true"], g, se)
                            wa["true"].append(true_wa[known])
                            wa["est"].append(_wa(body, t, est.betas, g, se))
                print(f"{source} seed {seed} x{t['f']:g} {t['clip']} {t['kind']} {t['init']}: " + ", ".join(
                    f"{'G' if k else '-'}{'H' if g else '-'} {100 * rows[(source, k, g)]['err'][t['f']][-1]:.2f} %"
                    for k in (False, True) for g in (False, True)), flush=True)
    return _summarise(rows, statures)


def _summarise(rows: dict, statures) -> dict:
    from htd_refine.metrics import aggregate

    out = {}
    print(f"\n{'camera':<7} {'ground':<6} {'height':<6} " + " ".join(
        f"{'x%g worst/mean' % f:>17}" for f in statures) + " " + " ".join(
        f"{'WA x%g est/true' % f:>15}" for f in statures) + "  pass")
    for (source, known, given), r in rows.items():
        errs = {f: (100 * max(v), 100 * float(np.mean(v))) for f, v in r["err"].items()}
        wa = {f: float(aggregate(d["est"]) / aggregate(d["true"])) for f, d in r["wa"].items()}
        ok = all(w <= 3.0 for w, _ in errs.values()) and all(v <= 1.05 for v in wa.values())
        out[f"{source} ground={'known' if known else 'unknown'} height={'given' if given else 'no'}"] = {
            "bone_err_worst_mean_pct": {f"x{f:g}": e for f, e in errs.items()},
            "wa_mpjpe_estimated_over_true": {f"x{f:g}": v for f, v in wa.items()}, "pass": ok,
            "tasks": {f"x{f:g}": len(v) for f, v in r["err"].items()}}
        note = ("" if wa else " (bones; WA not run)") + (
            " (floor unused: camera from the roots)" if known and source == "roots" else "")
        print(f"{source:<7} {'known' if known else '-':<6} {'given' if given else '-':<6} " + " ".join(
            f"{'%.2f / %.2f %%' % errs[f]:>17}" for f in statures) + " " + " ".join(
            f"{('%.3f' % wa[f]) if f in wa else '-':>15}" for f in statures) + f"  {'yes' if ok else 'NO'}{note}")
    return out
