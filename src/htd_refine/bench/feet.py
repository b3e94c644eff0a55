"""Feet and amplitude columns of the benchmark (issue 21): per method, against the GT of the clip.

* the ground of each motion is its own (:func:`htd_refine.metrics.feet.own_ground`: a fit to its foot points
  at the GT's planted frames), so the init's world offset from the GT's is not counted as penetration;
* penetration, floating, contact height, skating ratio (:func:`~htd_refine.metrics.feet.feet_metrics`,
  planted feet and still points from the GT);
* amplitude kept: each clip's peak speed / range of motion of the wrists and ankles (SMPL 20/21, 7/8)
  as a share of the GT's, mean of left and right, one value per clip (pooled as the mean over clips).

Values are per-frame arrays (one per clip for the amplitude), so the runner pools them like every
other metric (concatenate, then mean).
"""
from __future__ import annotations

import numpy as np

from ..metrics import aggregate, foot_sliding, jitter
from ..metrics.feet import FEET_METRIC_KEYS, FEET_METRIC_UNITS, amplitude_kept, feet_metrics, fit_ground

AMPLITUDE_KEYS = ("wrist_speed_kept", "ankle_speed_kept", "wrist_rom_kept", "ankle_rom_kept")
#: every column this module adds to a method's metrics
FEET_KEYS = ("fs",) + FEET_METRIC_KEYS + AMPLITUDE_KEYS
UNITS = {**FEET_METRIC_UNITS, "fs": "mm", **{k: "% of GT" for k in AMPLITUDE_KEYS}}
TITLES = {"fs": "FS", "pen_freq": "Pen. freq", "pen_depth": "Pen. depth", "float_freq": "Float freq",
          "contact_height": "Contact h", "skate_ratio": "Skate ratio", "pops": "Pops",
          "wrist_speed_kept": "Wrist speed", "ankle_speed_kept": "Ankle speed", "wrist_rom_kept": "Wrist ROM",
          "ankle_rom_kept": "Ankle ROM"}
WRISTS, ANKLES = (20, 21), (7, 8)


def gt_ground(gt):
    return fit_ground(np.asarray(gt.feet, np.float64), gt.fps)


def feet_per_frame(pred_joints, pred_feet, gt, ground=None) -> dict:
    """Per-frame arrays of :data:`FEET_KEYS` but ``fs`` (the runner's own) for one prediction (ground None:
    the prediction's own)."""
    out = feet_metrics(pred_feet, gt.feet, ground, gt.fps, per_frame=True)
    k = amplitude_kept(pred_joints, gt.joints, gt.fps, WRISTS + ANKLES)
    out["wrist_speed_kept"] = np.array([np.nanmean(k["peak_speed"][:2])])
    out["ankle_speed_kept"] = np.array([np.nanmean(k["peak_speed"][2:])])
    out["wrist_rom_kept"] = np.array([np.nanmean(k["rom"][:2])])
    out["ankle_rom_kept"] = np.array([np.nanmean(k["rom"][2:])])
    return out


def gt_reference(test) -> dict:
    """The GT's own values (the floor a faithful motion sits at): FS, feet metrics against itself, jitter, grounds."""
    per: dict = {k: [] for k in ("fs",) + FEET_METRIC_KEYS}
    grounds = []
    for g in test:
        ground = gt_ground(g)
        grounds.append(ground.as_dict())
        per["fs"].append(foot_sliding(g.feet, g.feet, per_frame=True))
        for k, v in feet_metrics(g.feet, g.feet, ground, g.fps, per_frame=True).items():
            per[k].append(v)
    out = {k: _none(aggregate(v)) for k, v in per.items()}
    out["jitter"] = _none(aggregate([jitter(g.joints, g.fps, per_frame=True) for g in test]))
    out["grounds"] = grounds
    return out


def _none(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _fmt(v, key):
    if v is None:
        return "–"
    return f"{float(v):.0f}" if key.endswith("_kept") or key == "pops" else f"{float(v):.1f}"


def feet_table(results: dict, key: str, inits, methods, row_label, markdown: bool = False, title: str = "") -> str:
    """Feet and amplitude columns of one (scene/source) key, with the GT's own row first.

    ``row_label(init, method)`` names a row (:func:`htd_refine.bench.tables.row_label`; passed in, as
    the tables module imports this one).
    """
    ref = (results.get("_meta") or {}).get("gt_feet") or {}
    head = ["Model"] + [f"{TITLES[k]} ({UNITS[k]})" for k in FEET_KEYS]
    rows = [
        ["ground truth"]
        + [_fmt(ref.get(k), k) if k in ref else ("100" if k.endswith("_kept") else "–") for k in FEET_KEYS]
    ]
    for init in inits:
        block = results.get(init, {}).get(key, {})
        for m in methods:
            if m in block:
                rows.append([row_label(init, m)] + [_fmt(block[m].get(k), k) for k in FEET_KEYS])
    if markdown:
        out = ([f"**{title}**", ""] if title else []) + [
            "| " + " | ".join(head) + " |",
            "|" + "|".join(["---"] + ["---:"] * len(FEET_KEYS)) + "|",
        ]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(out)
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    line = lambda c: "  ".join(s.ljust(widths[0]) if i == 0 else s.rjust(widths[i]) for i, s in enumerate(c))  # noqa: E731
    rule = "-" * len(line(head))
    return "\n".join(([title] if title else []) + [rule, line(head), rule] + [line(r) for r in rows] + [rule])
