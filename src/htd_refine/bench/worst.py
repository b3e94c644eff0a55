"""The worst case, not only means: per-clip ratios refined / init (issue 25).

For each init and ``scene/source`` cell: the per-clip ratios of a method's WA-MPJPE, RTE and FS to
the init's, the worst clip of each, how many clips got worse (ratio > 1) and how many broke the
limits (WA-MPJPE > ×1.10, RTE > ×1.50); from the result guard, how many runs ended with a
reprojection against their own keypoints worse than the init's *without* being marked a fallback
(must be 0), and how many were retried, marked "uncertain" or fell back. The clips over either limit are split by
the guard's status: *unmarked* ("ok": written as a plain success) and *marked* (``fallback_init``, ``uncertain``,
``retried``: each written with a ``warning:`` line and its status in the npz, the report and the batch manifest),
so the issue's "no clip worse unless marked" reads as ``over_limit_unmarked`` = 0. Checked per clip, never pooled.
"""
from __future__ import annotations

import math
from typing import Optional

RATIO_METRICS = ("wa_mpjpe", "rte", "fs")
LIMITS = {"wa_mpjpe": 1.10, "rte": 1.50}
#: guard statuses that mark a run (a ``warning:`` line, the status in the outputs); "ok" (or no guard) does not
MARKED = ("fallback_init", "uncertain", "retried")


def _ratio(a, b) -> Optional[float]:
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return None
    return a / b


def clip_ratios(pc: dict, method: str = "htd_refine") -> dict:
    """One per-clip record's ratios method / init of :data:`RATIO_METRICS` (None where either value is missing,
    not finite or the init's is not positive)."""
    m = pc["metrics"]
    return {k: _ratio(m.get(method, {}).get(k), m.get("init", {}).get(k)) for k in RATIO_METRICS}


def task_key(pc: dict) -> tuple:
    """A per-clip record's task: ``(clip, scene, camera_source, init)``."""
    return (pc["clip"], pc["scene"], pc["camera_source"], pc["init"])


def per_clip_by_task(res: dict) -> dict:
    """A bench result's per-clip records keyed by :func:`task_key`."""
    return {task_key(p): p for p in res["_meta"]["per_clip"]}


def over_limits(ratios: dict) -> bool:
    """Whether ratios (:func:`clip_ratios`) break any of :data:`LIMITS`."""
    return any(ratios.get(k) is not None and ratios[k] > lim for k, lim in LIMITS.items())


def worst_case(res: dict, method: str = "htd_refine") -> list[dict]:
    """One row per (init, cell) with per-metric worst ratios (see the module docstring)."""
    rows: dict = {}
    for pc in res.get("_meta", {}).get("per_clip", []):
        m = pc["metrics"]
        if method not in m or "init" not in m:
            continue
        key = (pc["init"], f"{pc['scene']}/{pc['camera_source']}")
        r = rows.setdefault(key, {"init": key[0], "cell": key[1], "clips": 0, "fallback": 0, "retried": 0,
                                  "reproj_worse_unmarked": 0, "worst": {}, "worse": {k: 0 for k in RATIO_METRICS},
                                  "over_limit": {k: 0 for k in LIMITS}, "uncertain": 0, "over_limit_unmarked": 0,
                                  "over_limit_marked": {k: 0 for k in MARKED}})
        r["clips"] += 1
        info = (pc.get("refine") or {}).get(method, {})
        st = info.get("guard")
        r["fallback"] += st == "fallback_init"
        r["retried"] += st == "retried"
        r["uncertain"] += st == "uncertain"
        ratios = clip_ratios(pc, method)
        if over_limits(ratios):
            if st in MARKED:
                r["over_limit_marked"][st] += 1
            else:
                r["over_limit_unmarked"] += 1
        ri, rr = info.get("reprojection_px_init"), info.get("reprojection_px_refined")
        if st != "fallback_init" and ri is not None and rr is not None and rr > ri * 1.02:
            r["reproj_worse_unmarked"] += 1
        for k, q in ratios.items():
            if q is None:
                continue
            r["worse"][k] += q > 1.0
            if k in LIMITS and q > LIMITS[k]:
                r["over_limit"][k] += 1
            w = r["worst"].get(k)
            if w is None or q > w["ratio"]:
                r["worst"][k] = {"ratio": q, "clip": pc["clip"], "init_value": m["init"].get(k),
                                 "value": m[method].get(k), "guard": st}
    return list(rows.values())


def worst_case_text(res: dict, method: str = "htd_refine", markdown: bool = False) -> str:
    """The worst-case table as text (a Markdown table with ``markdown``)."""
    rows = worst_case(res, method)
    if not rows:
        return ""
    head = ["init", "cell", "clips"] + [f"worst {k} ratio (clip)" for k in RATIO_METRICS] + \
        ["worse WA/RTE/FS", "WA>1.1 / RTE>1.5", "over, unmarked / marked", "reproj worse, unmarked", "retried",
         "uncertain", "fallback"]
    lines = []
    for r in rows:
        cells = [r["init"], r["cell"], str(r["clips"])]
        for k in RATIO_METRICS:
            w = r["worst"].get(k)
            cells.append("–" if w is None else f"{w['ratio']:.2f} ({w['clip']})")
        cells += ["/".join(str(r["worse"][k]) for k in RATIO_METRICS),
                  "/".join(str(r["over_limit"][k]) for k in LIMITS),
                  f"{r['over_limit_unmarked']} / {sum(r['over_limit_marked'].values())}",
                  str(r["reproj_worse_unmarked"]), str(r["retried"]), str(r["uncertain"]), str(r["fallback"])]
        lines.append(cells)
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(c) + " |" for c in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(c[i]) for c in lines)) for i, h in enumerate(head)]
    fmt = lambda cs: "  ".join(c.ljust(w) for c, w in zip(cs, widths))  # noqa: E731
    return "\n".join([f"Worst case per clip ({method} / init)", fmt(head)] + [fmt(c) for c in lines])


def summary(res: dict, method: str = "htd_refine") -> dict:
    """Totals over every cell: clips, clips over each limit, those over either limit unmarked and marked (by status),
    unmarked reprojection regressions, retries, "uncertain" marks, fallbacks."""
    rows = worst_case(res, method)
    return {
        "clips": sum(r["clips"] for r in rows),
        "over_limit": {k: sum(r["over_limit"][k] for r in rows) for k in LIMITS},
        "worse": {k: sum(r["worse"][k] for r in rows) for k in RATIO_METRICS},
        "reproj_worse_unmarked": sum(r["reproj_worse_unmarked"] for r in rows),
        "over_limit_unmarked": sum(r["over_limit_unmarked"] for r in rows),
        "over_limit_marked": {k: sum(r["over_limit_marked"][k] for r in rows) for k in MARKED},
        "retried": sum(r["retried"] for r in rows),
        "uncertain": sum(r["uncertain"] for r in rows),
        "fallback": sum(r["fallback"] for r in rows),
        "worst": {
            k: max((r["worst"][k]["ratio"] for r in rows if k in r["worst"]), default=None) for k in RATIO_METRICS
        },
    }
