"""``htd-refine eval``: score a predicted motion (.npz) against ground truth (.npz).

Each file holds ``joints_world`` (T, J, 3) metres, world frame y-up;
optionally ``feet_world`` (T, 4, 3), ``R_w2c`` (T, 3, 3) with ``t_w2c``
(T, 3), and a scalar ``fps``. Prints the paper's table columns and can write
them as JSON (keys :data:`htd_refine.metrics.METRIC_KEYS`, NaN as null).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from htd_refine.core.errors import InputError

if TYPE_CHECKING:
    import numpy as np

# numpy, io and metrics load inside the functions: the parser must build without them (issue 26).
DEFAULT_FPS = 30.0
COLUMN_TITLES = {
    "jitter": "Jitter",
    "fs": "FS",
    "mpjve": "MPJVE",
    "mpjae": "MPJAE",
    "wa_mpjpe": "WA-MPJPE",
    "w_mpjpe": "W-MPJPE",
    "rte": "RTE",
    "pa_mpjpe": "PA-MPJPE",
}
# Trailing shape each field must have; T is checked separately.
FIELD_SHAPES = {"joints_world": (None, 3), "feet_world": (4, 3), "R_w2c": (3, 3), "t_w2c": (3,)}



class EvalInputError(InputError):
    """A user-facing input problem; the message names the file and field."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the ``eval`` options on ``parser``."""
    parser.add_argument("--pred", required=True, type=Path, help="predicted motion .npz")
    parser.add_argument("--gt", required=True, type=Path, help="ground-truth motion .npz")
    parser.add_argument(
        "--fps", type=float, default=None,
        help=f"frame rate; default: the 'fps' stored in the files, else {DEFAULT_FPS:g}",
    )
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the metrics to this JSON file")
    parser.add_argument("--force", action="store_true", help="allow --json to replace one of the input files")
    parser.add_argument(
        "--ground",
        default="auto",
        metavar="auto|y=H",
        help="ground of the feet metrics: auto (default: each motion's own, a robust plane fit to its feet where "
        "the GT's are planted) or y=H (a level ground at H metres for both)",
    )


def _load(path: Path, label: str) -> dict[str, np.ndarray]:
    import numpy as np

    from htd_refine.io.units import looks_like_centimetres
    from htd_refine.io.validate import MAX_TRANSL_M, check_fps, check_max_abs, check_rotations

    try:
        with np.load(path, allow_pickle=False) as data:
            raw = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise EvalInputError(f"{label} file {path}: not found") from None
    except IsADirectoryError:
        raise EvalInputError(f"{label} file {path}: is a folder, expected an .npz file") from None
    except Exception as exc:  # empty, truncated, not a zip, object arrays (pickles are refused)
        why = str(exc).splitlines()[0][:120] if str(exc) else exc.__class__.__name__
        raise EvalInputError(f"{label} file {path}: cannot read as .npz ({why})") from None

    if "joints_world" not in raw:
        raise EvalInputError(f"{label} file {path}: missing required field 'joints_world' (T, J, 3)")
    if ("R_w2c" in raw) != ("t_w2c" in raw):
        have, lack = ("R_w2c", "t_w2c") if "R_w2c" in raw else ("t_w2c", "R_w2c")
        raise EvalInputError(f"{label} file {path}: has '{have}' but missing field '{lack}'")

    out: dict[str, np.ndarray] = {}
    T = None
    for name, trailing in FIELD_SHAPES.items():
        if name not in raw:
            continue
        arr = raw[name]
        if not np.issubdtype(arr.dtype, np.number):
            raise EvalInputError(f"{label} file {path}: field '{name}' is not numeric (dtype {arr.dtype})")
        ok = arr.ndim == 1 + len(trailing) and all(w is None or w == s for w, s in zip(trailing, arr.shape[1:]))
        if not ok:
            want = "(T, " + ", ".join("J" if w is None else str(w) for w in trailing) + ")"
            raise EvalInputError(f"{label} file {path}: field '{name}' has shape {arr.shape}, expected {want}")
        arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            raise EvalInputError(f"{label} file {path}: field '{name}' contains NaN or Inf")
        try:  # the checks every input goes through (htd_refine.io.validate)
            if name == "R_w2c":
                check_rotations(arr, f"{label} file {path}", name)
            elif name in ("joints_world", "feet_world", "t_w2c"):
                check_max_abs(arr, f"{label} file {path}", name, MAX_TRANSL_M, "m", per_row=True)
        except InputError as e:
            raise EvalInputError(str(e)) from None
        if T is None:
            T = arr.shape[0]
        elif arr.shape[0] != T:
            raise EvalInputError(
                f"{label} file {path}: field '{name}' has {arr.shape[0]} frames but 'joints_world' has {T}"
            )
        out[name] = arr
    if T < 4:
        raise EvalInputError(f"{label} file {path}: 'joints_world' has {T} frames, need at least 4")

    if "fps" in raw:
        fps = np.asarray(raw["fps"])
        if fps.size != 1 or not np.issubdtype(fps.dtype, np.number):
            raise EvalInputError(
                f"{label} file {path}: field 'fps' must be one positive number "
                f"(got dtype {fps.dtype}, shape {tuple(fps.shape)})"
            )
        try:
            out["fps"] = np.float64(check_fps(fps, f"{label} file {path}", "fps"))
        except InputError as e:
            raise EvalInputError(str(e)) from None
    # the one centimetre rule of the readers, on the root joint
    if looks_like_centimetres(transl_world=out["joints_world"][:, 0], fps=float(out.get("fps", DEFAULT_FPS))):
        print(
            f"note: {label} file {path}: 'joints_world' looks like centimetres (body far beyond any plausible "
            "distance in metres); divided lengths by 100",
            file=sys.stderr,
        )
        for k in ("joints_world", "feet_world", "t_w2c"):
            if k in out:
                out[k] = out[k] * 0.01
    return out


def _resolve_fps(cli_fps: float | None, pred: dict, gt: dict, args) -> float:
    from htd_refine.io.validate import check_fps

    if cli_fps is not None:
        try:
            return check_fps(cli_fps, "option --fps", "fps")
        except InputError as e:
            raise EvalInputError(str(e)) from None
    stored = {label: float(d["fps"]) for label, d in (("pred", pred), ("gt", gt)) if "fps" in d}
    if len(stored) == 2 and not math.isclose(stored["pred"], stored["gt"], rel_tol=1e-6):
        raise EvalInputError(
            f"fps differs: {args.pred} has {stored['pred']:g}, {args.gt} has {stored['gt']:g}; pass --fps"
        )
    return next(iter(stored.values()), DEFAULT_FPS)


def _check_pair(pred: dict, gt: dict, args) -> None:
    pj, gj = pred["joints_world"], gt["joints_world"]
    if pj.shape[0] != gj.shape[0]:
        raise EvalInputError(f"length mismatch: {args.pred} has {pj.shape[0]} frames, {args.gt} has {gj.shape[0]}")
    if pj.shape[1] != gj.shape[1]:
        raise EvalInputError(f"joint count mismatch: {args.pred} has {pj.shape[1]} joints, {args.gt} has {gj.shape[1]}")
    if pj.shape[1] < 3:
        raise EvalInputError(f"'joints_world' needs at least 3 joints (root and two hips), got {pj.shape[1]}")


def format_table(metrics: dict[str, float]) -> str:
    """Two-line text table of the paper's columns, with units in the header."""
    from htd_refine.metrics import METRIC_KEYS, METRIC_UNITS

    heads = [f"{COLUMN_TITLES[k]} [{METRIC_UNITS[k]}]" for k in METRIC_KEYS]
    cells = ["nan" if math.isnan(metrics[k]) else f"{metrics[k]:.2f}" for k in METRIC_KEYS]
    widths = [max(len(h), len(c)) for h, c in zip(heads, cells)]
    return "\n".join("  ".join(s.rjust(w) for s, w in zip(row, widths)) for row in (heads, cells))


def write_json_atomic(path: Path, metrics: dict[str, float]) -> None:
    """Write ``metrics`` atomically (:func:`htd_refine.io.atomic.save_json`); NaN/Inf as null, never a non-finite
    number.

    Keys: :data:`METRIC_KEYS`, then the feet metrics (:data:`FEET_JSON_KEYS`) when both files have ``feet_world``."""
    from htd_refine.io.atomic import save_json
    from htd_refine.metrics import METRIC_KEYS

    keys = list(METRIC_KEYS) + [k for k in FEET_JSON_KEYS if k in metrics]
    save_json(path, {k: (float(metrics[k]) if math.isfinite(metrics[k]) else None) for k in keys})


#: feet metrics of ``eval`` (htd_refine.metrics.feet; planted feet and still points from the GT), then the GT's own
#: values of the same (``gt_``), and the peak speed / range of motion kept (% of the GT's) of the wrists and ankles
FEET_JSON_KEYS = (
    "pen_freq",
    "pen_depth",
    "float_freq",
    "contact_height",
    "skate_ratio",
    "pops",
    "gt_fs",
    "gt_pen_freq",
    "gt_pen_depth",
    "gt_float_freq",
    "gt_contact_height",
    "gt_skate_ratio",
    "ground_height",
    "wrist_speed_kept",
    "ankle_speed_kept",
    "wrist_rom_kept",
    "ankle_rom_kept",
)


def _feet_units() -> dict[str, str]:
    """Units of the printed feet columns: :data:`~htd_refine.metrics.feet.FEET_METRIC_UNITS` and the amplitude kept."""
    from htd_refine.metrics.feet import FEET_METRIC_UNITS  # numpy: not at import (the parser stays light)

    return {**FEET_METRIC_UNITS, "wrist_speed_kept": "% of GT", "ankle_speed_kept": "% of GT"}


def feet_summary(pred: dict, gt: dict, fps: float, ground_spec="auto") -> dict[str, float]:
    """Feet and amplitude metrics (empty when a file lacks ``feet_world``); docs/metrics.md "Feet and ground"."""
    import numpy as np

    from htd_refine.metrics import foot_sliding
    from htd_refine.metrics.feet import amplitude_kept, feet_metrics, own_ground, parse_ground

    if "feet_world" not in pred or "feet_world" not in gt:
        return {}
    g = parse_ground(ground_spec)
    if g is None:
        return {}
    # auto: each motion against its own ground (a plane fitted to its feet where the GT's are planted)
    ground = own_ground(pred["feet_world"], gt["feet_world"], fps) if g == "auto" else g
    out = feet_metrics(pred["feet_world"], gt["feet_world"], ground, fps)
    mine = feet_metrics(gt["feet_world"], gt["feet_world"], None if g == "auto" else g, fps)
    out.update({f"gt_{k}": v for k, v in mine.items() if k != "pops"})
    out["gt_fs"] = foot_sliding(gt["feet_world"], gt["feet_world"])
    out["ground_height"] = ground.height
    J = pred["joints_world"].shape[1]
    if J >= 22:  # SMPL order: wrists 20/21, ankles 7/8
        k = amplitude_kept(pred["joints_world"], gt["joints_world"], fps, (20, 21, 7, 8))
        out.update(
            wrist_speed_kept=float(np.nanmean(k["peak_speed"][:2])),
            ankle_speed_kept=float(np.nanmean(k["peak_speed"][2:])),
            wrist_rom_kept=float(np.nanmean(k["rom"][:2])),
            ankle_rom_kept=float(np.nanmean(k["rom"][2:])),
        )
    return out


def format_feet_table(feet: dict[str, float]) -> str:
    """Feet metrics of the prediction and, below them, the GT's own."""
    units = _feet_units()
    keys = [k for k in units if k in feet]
    heads = [f"{k} [{units[k]}]" for k in keys]
    cells = ["nan" if math.isnan(feet[k]) else f"{feet[k]:.2f}" for k in keys]
    gt = [
        ("nan" if math.isnan(feet.get(f"gt_{k}", float("nan"))) else f"{feet[f'gt_{k}']:.2f}")
        if f"gt_{k}" in feet
        else ("0.00" if k == "pops" else "100.00")
        for k in keys
    ]
    widths = [max(len(h), len(c), len(g)) for h, c, g in zip(heads, cells, gt)]
    rows = [heads, cells, gt]
    lines = ["  ".join(s.rjust(w) for s, w in zip(r, widths)) for r in rows]
    lines[1] += "  (pred)"
    lines[2] += (
        f"  (GT itself; GT FS {feet.get('gt_fs', float('nan')):.2f} mm; ground y = {feet['ground_height']:.3f} m)"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the evaluation; returns 0, or 2 on an input error (message on stderr)."""
    from htd_refine.io.atomic import check_outputs
    from htd_refine.metrics import evaluate_motion

    try:
        check_outputs(args, [("--json", args.json)])
        pred = _load(args.pred, "pred")
        gt = _load(args.gt, "gt")
        _check_pair(pred, gt, args)
        fps = _resolve_fps(args.fps, pred, gt, args)
    except InputError as exc:  # EvalInputError and OutputError (a --json path that cannot be written)
        print(f"htd-refine eval: error: {exc}", file=sys.stderr)
        return 2

    result = evaluate_motion(pred, gt, fps=fps)
    print(format_table(result.metrics))
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    metrics = dict(result.metrics)
    try:
        feet = feet_summary(pred, gt, fps, getattr(args, "ground", "auto"))
    except ValueError as exc:
        print(f"htd-refine eval: error: {exc}", file=sys.stderr)
        return 2
    if feet:
        print(format_feet_table(feet))
        metrics.update(feet)

    if args.json is not None:
        try:
            write_json_atomic(args.json, metrics)
        except InputError as exc:  # OutputError names args.json, not the temporary file
            print(f"htd-refine eval: error: {exc}", file=sys.stderr)
            return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (the package CLI registers :func:`add_arguments`/:func:`run`)."""
    parser = argparse.ArgumentParser(prog="htd-refine eval", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
