"""The tables of :mod:`stress_root_depth` (issue 25, twelfth pass): the unmarked clips over a limit beside the rest.

    python benchmarks/stress_root_depth.py --rows rd0.json ... --table
    python benchmarks/stress_root_depth.py --rows rd0.json ... --summary

Every guard figure is shown as its headroom, result / limit (a check fails above 1), so clips over a never-worse
limit and clips within it can be set side by side. Rows come from :func:`stress_root_depth.row_for`.
"""
from __future__ import annotations

import numpy as np
from stress_skate_compose import over

from htd_refine.bench.worst import LIMITS
from htd_refine.optim.guard_path import PATH_MOVE_PCT
from htd_refine.optim.guard_uncertain import UNCERTAIN_PATH_PCT
from htd_refine.optim.scale_guard import STATIC_CAMERA_M

#: guard figures compared as (input, result, limit) triples: their headroom result / limit
TRIPLES = ("reprojection_px_mean", "reprojection_px_median", "velocity_residual_mps", "jitter", "root_travel_m",
           "pose_change_m")


def headroom(r) -> dict:
    """Per guard figure of one row, result / limit (above 1 fails), and the two-run and path checks' path moves
    over their thresholds; NaN where the guard did not compute it."""
    g = r["guard"]
    out = {}
    for k in TRIPLES:
        v = g.get(k)
        out[k] = (v[1] / v[2]) if v and v[1] is not None and v[2] else float("nan")
    pc = (g.get("path_check") or {}).get("path_from_input_pct")
    out["path_check"] = pc / PATH_MOVE_PCT if pc is not None else float("nan")
    two = [(g.get(n) or {}).get("path_disagreement_pct") for n in ("scale_check", "declined_check")]
    two = [x for x in two if x is not None]
    out["two_run"] = max(two) / UNCERTAIN_PATH_PCT if two else float("nan")
    sp = r["split"]
    out["depth_move_pct"] = 100.0 * (sp["depth_ref_m"] / sp["depth_init_m"] - 1.0)
    out["profile_change"] = sp["logdepth_profile_change"]
    out["start_move_m"] = r["start_move_m"]
    out["start_misfit_rel"] = r["start_misfit_rel"] if r["start_misfit_rel"] is not None else float("nan")
    out["axis_share_ref"] = sp["rte_err_along_axis_ref"]
    return out


def which(r) -> str:
    d = r["default"]
    wa, rte = d["wa"] > LIMITS["wa_mpjpe"] * r["init_wa"], d["rte"] > LIMITS["rte"] * r["init_rte"]
    return "WA+RTE" if wa and rte else "WA" if wa else "RTE" if rte else "-"


def static(r) -> bool:
    return r["camera_travel_m"] < STATIC_CAMERA_M


def _fmt(x) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.2f}"


def root_error_cm(r, path_m=None) -> str:
    """The init's and the refined motion's mean root error (RTE's, cm: RTE % × the true path length) and where the
    init's RTE lies among ``r``'s peers (``path_m``: the true path length, m, where the row lacks it)."""
    p = r["split"].get("gt_path_m", path_m)
    if p is None:
        return "–"
    return f"{r['init_rte'] * p:.1f} → {r['default']['rte'] * p:.1f}"


def table(rows, paths=None) -> str:
    """The unmarked clips over a limit, one markdown line each, then the headroom percentiles of the clips within the
    limits (static / moving cameras) and of the marked ones. ``paths``: clip name → true root path length (m), for
    rows made before :func:`stress_root_depth.depth_split` recorded it."""
    keys = list(headroom(rows[0]))
    head = "| seed | init | scene/source | clip | cam m | T | limit | WA / RTE ratio | root error cm | s (right) | " + \
        " | ".join(keys) + " |"
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    bad = [r for r in rows if over(r, "default") and r["guard"]["status"] == "ok"]
    for r in bad:
        h, d = headroom(r), r["default"]
        out.append(f"| {r['seed']} | {r['init']} | {r['scene']}/{r['source']} | {r['clip'][:18]} | "
                   f"{r['camera_travel_m']:.2f} | {r['frames']} | {which(r)} | {d['wa'] / r['init_wa']:.2f} / "
                   f"{d['rte'] / r['init_rte']:.2f} | {root_error_cm(r, (paths or {}).get(r['clip']))} | "
                   f"{r['s']:.2f} ({r['right']:.2f}) | " + " | ".join(_fmt(h[k]) for k in keys) + " |")
    out.append("")
    out.append("| within the limits (5th / 50th / 95th pct) | n | " + " | ".join(keys) + " |")
    out.append("|" + "---|" * (len(keys) + 2))
    groups = (("static camera, within", [r for r in rows if not over(r, "default") and static(r)]),
              ("moving camera, within", [r for r in rows if not over(r, "default") and not static(r)]),
              ("over a limit, marked", [r for r in rows if over(r, "default") and r["guard"]["status"] != "ok"]),
              ("over a limit, unmarked", bad))
    for name, grp in groups:
        if not grp:
            continue
        hs = [headroom(r) for r in grp]
        cells = []
        for k in keys:
            v = np.array([h[k] for h in hs], float)
            v = v[np.isfinite(v)]
            cells.append("–" if not len(v) else "/".join(f"{x:.2f}" for x in np.percentile(v, [5, 50, 95])))
        out.append(f"| {name} | {len(grp)} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _count(rows, pick) -> tuple[int, int, float, int]:
    """(over a limit, of them unmarked, pooled WA-MPJPE mm, runs changed) when ``pick(r)`` names the run kept."""
    n_over = n_un = n_ch = 0
    wa = 0.0
    for r in rows:
        name = pick(r)
        n_ch += name != "default"
        o = over(r, name)
        n_over += o
        n_un += o and (name != "default" or r["guard"]["status"] == "ok")
        wa += r[name]["wa"]
    return n_over, n_un, wa / max(len(rows), 1), n_ch


def summary(rows) -> str:
    """Each candidate kept everywhere, on static cameras only, and where the guard left the run ``ok``: clips over a
    limit (unmarked: a changed run counts as unmarked, it is written as a success), pooled WA-MPJPE, reprojection."""
    out = []
    base = _count(rows, lambda r: "default")
    out.append(f"{len(rows)} tasks; default: {base[0]} over a limit, {base[1]} unmarked, pooled WA-MPJPE {base[2]:.2f}")
    for name in ("ray_init", "ray_tau2", "ray_tau5", "anchor_w"):
        for where, cond in (("everywhere", lambda r: True), ("static cameras", static)):
            c = _count(rows, lambda r, n=name, f=cond: n if f(r) else "default")
            rp = np.median([r[name]["reproj"] / max(r["default"]["reproj"], 1e-9) for r in rows if cond(r)])
            out.append(f"{name:9s} {where:15s}: {c[3]} changed, over {base[0]} -> {c[0]} (unmarked {base[1]} -> "
                       f"{c[1]}), pooled WA-MPJPE {base[2]:.2f} -> {c[2]:.2f} mm; reprojection x{rp:.2f} (median)")
    return "\n".join(out)


def mark_sweep(rows, misfits=(0.8, 1.0, 1.15, 1.3)) -> str:
    """A candidate mark: ``uncertain`` on a static camera where the robust start moved an init at least ``m`` box
    heights off its keypoints (``start_misfit_rel``). Per threshold: flagged, of them over a limit and unmarked
    before, false alarms (flagged, within the limits, ``ok`` before) as a share of every task."""
    out = []
    for m in misfits:
        f = [r for r in rows if static(r) and r["start"] and (r["start_misfit_rel"] or 0.0) >= m
             and r["guard"]["status"] == "ok"]
        caught = sum(over(r, "default") for r in f)
        out.append(f"static camera, start misfit >= {m:.2f} box heights: flagged {len(f)}, {caught} over a limit "
                   f"(unmarked before), {len(f) - caught} false alarms ({100.0 * (len(f) - caught) / len(rows):.1f} "
                   "% of the tasks)")
    return "\n".join(out)
