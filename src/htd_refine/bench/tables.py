"""Benchmark tables laid out like the paper's Tables 1 (moving camera), 2 (static camera) and 4 (ablation).

Input is the runner's result ``{init: {"<scene>/<source>": {method: {metric: value}}}}`` (a bare
``scene`` key, as older results have, is read as that scene with the ``roots`` source)
(:func:`htd_refine.bench.runner.run_benchmark`). Rows are the init, then "init + method";
columns the paper's metrics with units (:data:`htd_refine.metrics.METRIC_UNITS`).
Plain text for the terminal, Markdown for the docs.
"""
from __future__ import annotations

from typing import Optional, Sequence

from ..metrics import METRIC_KEYS, METRIC_UNITS

COLUMN_TITLES = {"jitter": "Jitter", "fs": "FS", "mpjve": "MPJVE", "mpjae": "MPJAE", "wa_mpjpe": "WA-MPJPE",
                 "w_mpjpe": "W-MPJPE", "rte": "RTE", "pa_mpjpe": "PA-MPJPE"}
INIT_TITLES = {"tram": "TRAM-like", "gvhmr": "GVHMR-like", "human3r": "Human3R-like"}
METHOD_TITLES = {
    "init": "", "traj_filter": "Traj-Filter (σ=3)", "savgol": "Savitzky–Golay", "one_euro": "One-Euro",
    "htd_refine": "HTD-Refine", "htd_wo_vel": "HTD-Refine (w/o vel)", "htd_wo_acc": "HTD-Refine (w/o acc)",
    "htd_wo_vel_acc": "HTD-Refine (w/o vel, w/o acc)", "htd_wo_postproc": "HTD-Refine (w/o post-proc)",
    "htd_wo_scale": "HTD-Refine (w/o scale calib.)", "htd_wo_guard": "HTD-Refine (w/o issue-25 guards)",
    "htd_wo_ground": "HTD-Refine (lock before #21, no ground)",
    "htd_ground_contact": "HTD-Refine (+ ground contacts)",
    "htd_ground_contact_depth": "HTD-Refine (+ ground contacts, depth only)",
}
SCENE_TITLES = {"moving": "moving camera (EMDB-like)", "static": "static camera (RICH-like)"}
SOURCE_TITLES = {"roots": "camera recovered from the init's roots", "exact": "exact camera (true, hand shake included)",
                 "slam": "SLAM camera (true + drift, layout scale x0.7-1.3)"}
SOURCE_ORDER = ("roots", "exact", "slam")


def split_key(key: str) -> tuple[str, str]:
    """(scene, source) of a result key ``"moving/exact"``; a bare scene key is the ``roots`` source."""
    scene, _, source = key.partition("/")
    return scene, source or "roots"


def key_title(key: str) -> str:
    scene, source = split_key(key)
    return f"{SCENE_TITLES.get(scene, scene)}, {SOURCE_TITLES.get(source, source)}"


def ordered_keys(results: dict, inits: Sequence[str], scenes: Sequence[str] = ("moving", "static")) -> list[str]:
    """Result keys present, moving before static, then by source (roots, exact, slam)."""
    present = {k for i in inits for k in results.get(i, {})}
    rank = lambda k: (list(scenes).index(split_key(k)[0]) if split_key(k)[0] in scenes else 9,  # noqa: E731
                      SOURCE_ORDER.index(split_key(k)[1]) if split_key(k)[1] in SOURCE_ORDER else 9, k)
    return sorted((k for k in present if split_key(k)[0] in scenes), key=rank)
#: Methods of the main tables and of the ablation table, in the paper's row order.
MAIN_METHODS = ("init", "traj_filter", "savgol", "one_euro", "htd_refine")
ABLATION_ROWS = ("init", "traj_filter", "htd_wo_vel_acc", "htd_wo_acc", "htd_wo_vel", "htd_wo_postproc", "htd_wo_scale",
                 "htd_refine")
#: Decimals per column, as the paper prints them.
DECIMALS = {"jitter": 1, "fs": 1, "mpjve": 2, "mpjae": 1, "wa_mpjpe": 1, "w_mpjpe": 1, "rte": 2, "pa_mpjpe": 1}


def row_label(init: str, method: str) -> str:
    base = INIT_TITLES.get(init, init)
    return base if method == "init" else f"{base} + {METHOD_TITLES.get(method, method)}"


def column_header(key: str, units: bool = True) -> str:
    return f"{COLUMN_TITLES[key]} ({METRIC_UNITS[key]})" if units else COLUMN_TITLES[key]


def _fmt(v, key: str) -> str:
    return "–" if v is None else f"{float(v):.{DECIMALS.get(key, 2)}f}"


def table_rows(results: dict, scene: str, inits: Sequence[str], methods: Sequence[str]) -> list[tuple[str, list]]:
    """(label, [value per metric]) rows; inits/methods absent from ``results`` are skipped."""
    rows = []
    for init in inits:
        block = results.get(init, {}).get(scene, {})
        for m in methods:
            if m in block:
                rows.append((row_label(init, m), [block[m].get(k) for k in METRIC_KEYS]))
    return rows


def _init_breaks(rows, inits):
    """Indices where a new init's block starts (for separators)."""
    starts, prev = set(), None
    for i, (label, _) in enumerate(rows):
        head = label.split(" + ")[0]
        if prev is not None and head != prev:
            starts.add(i)
        prev = head
    return starts


def format_text(results: dict, scene: str, inits: Sequence[str], methods: Sequence[str], title: str = "") -> str:
    """A fixed-width table for the terminal."""
    rows = table_rows(results, scene, inits, methods)
    headers = ["Model"] + [column_header(k) for k in METRIC_KEYS]
    cells = [[label] + [_fmt(v, k) for v, k in zip(vals, METRIC_KEYS)] for label, vals in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = lambda c: "  ".join(s.ljust(widths[0]) if i == 0 else s.rjust(widths[i]) for i, s in enumerate(c))  # noqa: E731
    rule = "-" * len(line(headers))
    out = ([title] if title else []) + [rule, line(headers), rule]
    breaks = _init_breaks(rows, inits)
    for i, c in enumerate(cells):
        if i in breaks:
            out.append(rule)
        out.append(line(c))
    out.append(rule)
    return "\n".join(out)


def format_markdown(results: dict, scene: str, inits: Sequence[str], methods: Sequence[str], title: str = "") -> str:
    """A Markdown table (best value per init block in bold is left to the reader: the numbers are raw)."""
    rows = table_rows(results, scene, inits, methods)
    headers = ["Model"] + [column_header(k) for k in METRIC_KEYS]
    out = ([f"**{title}**", ""] if title else []) + ["| " + " | ".join(headers) + " |",
                                                    "|" + "|".join(["---"] + ["---:"] * len(METRIC_KEYS)) + "|"]
    for label, vals in rows:
        out.append("| " + " | ".join([label] + [_fmt(v, k) for v, k in zip(vals, METRIC_KEYS)]) + " |")
    return "\n".join(out)


def paper_tables(results: dict, markdown: bool = False, inits: Optional[Sequence[str]] = None) -> str:
    """Table 1 (moving), Table 2 (static) and Table 4 (ablation, TRAM-like, each scene present)."""
    fmt = format_markdown if markdown else format_text
    inits = list(inits or [k for k in results if not k.startswith("_")])
    keys = ordered_keys(results, inits)
    parts = []
    for key in keys:
        num = 1 if split_key(key)[0] == "moving" else 2
        parts.append(fmt(results, key, inits, MAIN_METHODS, f"Table {num}-style: {key_title(key)}"))
    abl_inits = [i for i in inits if any(m in results.get(i, {}).get(k, {}) for k in keys for m in ABLATION_ROWS[2:-1])]
    gt_jit = (results.get("_meta") or {}).get("gt_jitter")
    for init in abl_inits:
        for key in keys:
            if any(m in results.get(init, {}).get(key, {}) for m in ABLATION_ROWS[2:-1]):
                parts.append(fmt(results, key, [init], ABLATION_ROWS,
                                 f"Table 4-style ablation: {INIT_TITLES.get(init, init)}, {key_title(key)}"))
    if gt_jit is not None:
        parts.append(f"GT jitter (the floor of a faithful motion): {gt_jit:.1f} (10 m/s^3)")
    from .feet import feet_table

    for key in keys:  # issue 21: feet on the ground and amplitude kept, beside FS
        if any("pops" in results.get(i, {}).get(key, {}).get(m, {}) for i in inits for m in MAIN_METHODS):
            parts.append(
                feet_table(
                    results,
                    key,
                    inits,
                    MAIN_METHODS + ("htd_wo_ground", "htd_ground_contact", "htd_ground_contact_depth"),
                    row_label,
                    markdown,
                    f"Feet and amplitude: {key_title(key)}",
                )
            )
    return "\n\n".join(parts)


__all__ = [
    "split_key",
    "key_title",
    "ordered_keys",
    "SOURCE_TITLES",
    "format_text",
    "format_markdown",
    "paper_tables",
    "table_rows",
    "row_label",
    "column_header",
    "MAIN_METHODS",
    "ABLATION_ROWS",
]
