"""The one-run "uncertain" mark (optim/guard_path) against the clips over a limit, from stress rows (issue 25).

    python benchmarks/stress_path_check.py --rows an0.json an1.json ... an13.json
    python benchmarks/stress_path_check.py --rows an0.json ... --static

``--rows``: :mod:`stress_anchor`'s JSONs (every stress task's default run, its root path's move from the input's,
``path_dev``, and the planted feet's slide of the run and of the refined body on the input's path, ``anchor_w``). For a
sweep of (slide ratio, path move) on moving cameras and at the shipped thresholds (``PATH_FEET_MARGIN``,
``PATH_MOVE_PCT``; with static cameras too, as first tried, and on moving cameras only, as shipped): how many
tasks the path check flags, how many of them are over a never-worse limit, how many it adds to the two-run mark of
:mod:`htd_refine.optim.guard_uncertain` (recomputed from the rows at its shipped thresholds), and both marks together.
``--static``: every clip over a limit on a static camera (centre travel < ``STATIC_CAMERA_M``) or a static scene,
with its start, scale and the path check's figures; ``--over``: every clip over a limit and the mark that catches it
(the two runs', the path check's, none); ``--fix``: a fix candidate, the refined body on the input's path where the
check flags (composed from the rows). A diagnosis from runs already made: no solve.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_anchor import pair  # noqa: E402
from stress_skate_compose import load_rows, over  # noqa: E402


def two_run_mark(r) -> bool:
    """Whether :func:`htd_refine.optim.guard_uncertain.uncertain_reason` marks a row (its shipped thresholds)."""
    from htd_refine.optim.guard_uncertain import UNCERTAIN_PATH_PCT, UNCERTAIN_SLIDE_MARGIN

    q = pair(r)
    m = 1.0 + UNCERTAIN_SLIDE_MARGIN
    return q is not None and q[2] > UNCERTAIN_PATH_PCT and 1.0 / m < q[3] < m


def ratio(r) -> float:
    """The planted feet's slide of the refined body on the input's path over the refined motion's."""
    d = r["default"]["skate"]
    return r["anchor_w"]["skate"] / d if d and d > 0 else float("nan")


def counts(rows, slide_ratio: float, path_pct: float, moving_only: bool = True) -> str:
    """One line: what the path check flags at these thresholds (``moving_only``: on moving cameras, as shipped;
    every stress clip is under 4 s)."""
    from htd_refine.optim.scale_guard import STATIC_CAMERA_M

    o = np.array([over(r, "default") for r in rows])
    u = np.array([two_run_mark(r) for r in rows])
    with np.errstate(invalid="ignore"):
        m = np.array([ratio(r) < slide_ratio and r["default"]["path_dev"] > path_pct
                      and (not moving_only or r["camera_travel_m"] >= STATIC_CAMERA_M) for r in rows])
    both = m | u
    return (f"slide ratio < {slide_ratio:.2f}, path > {path_pct:.1f} %: flagged {m.sum()} ({(m & o).sum()} over a "
            f"limit) | not marked by the two runs {(m & ~u).sum()} ({(m & ~u & o).sum()} over) | both marks "
            f"{both.sum()}: {(both & o).sum()} of {o.sum()} over a limit, {(both & ~o).sum()} false alarms")


def static_lines(rows) -> str:
    from htd_refine.optim.scale_guard import STATIC_CAMERA_M

    out = []
    for r in rows:
        if not over(r, "default") or not (r["scene"] == "static" or r["camera_travel_m"] < STATIC_CAMERA_M):
            continue
        d = r["default"]
        out.append(f"s{r['seed']} {r['init']} {r['scene']}/{r['source']} {r['clip'][:16]} camera travel "
                   f"{r['camera_travel_m']:.2f} m: WA x{d['wa'] / r['init_wa']:.2f} "
                   f"RTE x{d['rte'] / r['init_rte']:.2f} "
                   f"(init RTE {r['init_rte']:.2f} %), right x{r['right']:.2f} s {r['s']:.2f}, start "
                   f"{int(r['start'])} ({r['start_move_m']:.2f} m, init {r['start_misfit_rel'] or 0:.2f} box heights "
                   f"off), path move {d['path_dev']:.1f} %, slide ratio {ratio(r):.2f}, two-run mark "
                   f"{int(two_run_mark(r))}")
    return "\n".join(out)


def over_lines(rows) -> str:
    """Every clip over a limit: which mark catches it (the two runs', the path check's on a moving camera, none)."""
    from htd_refine.optim.guard_path import PATH_FEET_MARGIN, PATH_MOVE_PCT
    from htd_refine.optim.scale_guard import STATIC_CAMERA_M

    out = []
    for r in rows:
        if not over(r, "default"):
            continue
        d = r["default"]
        path = (r["camera_travel_m"] >= STATIC_CAMERA_M and d["path_dev"] > PATH_MOVE_PCT
                and ratio(r) < 1.0 - PATH_FEET_MARGIN)
        mark = "two runs" if two_run_mark(r) else ("path check" if path else "none")
        out.append(f"s{r['seed']} {r['init']} {r['scene']}/{r['source']} {r['clip'][:16]}: "
                   f"WA x{d['wa'] / r['init_wa']:.2f} RTE x{d['rte'] / r['init_rte']:.2f}, camera travel "
                   f"{r['camera_travel_m']:.2f} m, path move "
                   f"{d['path_dev']:.1f} %, slide ratio {ratio(r):.2f}: marked by {mark}")
    return "\n".join(out)


def flagged(r) -> bool:
    """Whether the shipped path check (moving cameras, ``PATH_MOVE_PCT``, ``PATH_FEET_MARGIN``) flags a row."""
    from htd_refine.optim.guard_path import PATH_FEET_MARGIN, PATH_MOVE_PCT
    from htd_refine.optim.scale_guard import STATIC_CAMERA_M

    d = r["default"]
    return bool(r["camera_travel_m"] >= STATIC_CAMERA_M and d["path_dev"] > PATH_MOVE_PCT
                and ratio(r) < 1.0 - PATH_FEET_MARGIN)


def fix_lines(rows) -> str:
    """A fix candidate (fixed on dev seeds 0-13 before seeds 18-19 were run): where the path check flags a run, write
    the refined body on the input's own root path (``anchor_w``, :func:`htd_refine.optim.guard_path.on_input_path`)
    instead of the refined motion. Per flagged task the change, then clips over a limit and pooled WA-MPJPE."""
    fl = [r for r in rows if flagged(r)]
    o0 = sum(over(r, "default") for r in rows)
    rem = sum(over(r, "default") and not over(r, "anchor_w") for r in fl)
    add = sum(over(r, "anchor_w") and not over(r, "default") for r in fl)
    wa0 = float(np.mean([r["default"]["wa"] for r in rows]))
    wa1 = wa0 + sum(r["anchor_w"]["wa"] - r["default"]["wa"] for r in fl) / max(len(rows), 1)
    out = []
    for r in fl:
        d, a, iw, ir = r["default"], r["anchor_w"], r["init_wa"], r["init_rte"]
        out.append(f"s{r['seed']} {r['init']} {r['scene']}/{r['source']} {r['clip'][:16]}: WA x{d['wa'] / iw:.2f} -> "
                   f"{a['wa'] / iw:.2f}, RTE x{d['rte'] / ir:.2f} -> {a['rte'] / ir:.2f}, reprojection "
                   f"{d['reproj']:.1f} -> {a['reproj']:.1f} px (init {r['init_judged']['reproj']:.0f})")
    better = sum(r["anchor_w"]["wa"] < r["default"]["wa"] for r in fl)
    out.append(f"{len(rows)} tasks, {len(fl)} flagged ({better} better, {len(fl) - better} worse by WA-MPJPE); clips "
               f"over a limit {o0} -> {o0 - rem + add} (removed {rem}, added {add}); pooled WA-MPJPE {wa0:.2f} -> "
               f"{wa1:.2f} mm")
    return "\n".join(out)


def main(argv=None) -> int:
    from htd_refine.optim.guard_path import PATH_FEET_MARGIN, PATH_MOVE_PCT

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", nargs="+", required=True)
    ap.add_argument("--static", action="store_true")
    ap.add_argument("--over", action="store_true", help="every clip over a limit and the mark that catches it")
    ap.add_argument("--fix", action="store_true", help="the candidate: the input's path where the check flags")
    a = ap.parse_args(argv)
    rows = load_rows(a.rows)
    if a.static or a.over or a.fix:
        print(static_lines(rows) if a.static else over_lines(rows) if a.over else fix_lines(rows))
        return 0
    print(f"{len(rows)} tasks")
    for s in (0.85, 0.9, 0.95, 1.0):
        for p in (1.5, 2.0, 3.0):
            print(counts(rows, s, p))
    print("shipped, static cameras too: " + counts(rows, 1.0 - PATH_FEET_MARGIN, PATH_MOVE_PCT, moving_only=False))
    print("shipped (moving cameras): " + counts(rows, 1.0 - PATH_FEET_MARGIN, PATH_MOVE_PCT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
