"""Are the clips over a never-worse limit root-path failures along the camera's depth axis? (issue 25, twelfth pass)

    PYTHONPATH=src python benchmarks/stress_root_depth.py --seed 0 --json rd0.json
    python benchmarks/stress_root_depth.py --rows rd0.json rd1.json ... [--table | --summary]

For every stress task (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales 0.5,2``;
:func:`scale_candidates.stress_cases`), the default refinement (the bench's own run, guard on) and:

* every figure the guard computed, beside its threshold (:func:`guard_checks`): reprojection, velocity-cue residual,
  jitter, root travel, pose change (the input's value, the result's, the limit), the post-solve checks' path
  disagreement and slides, the path check's move and slides, the status and its reason;
* where the root moved, in camera space (each motion through its own camera; :func:`depth_split`): the root's move
  from the init along the init's ray (depth, m) and across it, and the part of each motion's world root error (after
  RTE's rigid alignment onto the truth) that lies along the camera's optical axis;
* candidates composed from the default run with no extra solve (:func:`along_ray`): the refined body with its root
  moved along its own ray (its reprojection of the root kept) so that the root's depth follows the init's profile
  (``ray_init``: the init's depth × the mean refined / init ratio) or stays within ``±tau`` of it in log depth
  (``ray_tau2``, ``ray_tau5``): a trust region on the root's depth-axis change. Of each: WA-MPJPE / RTE and what the
  input can judge (reprojection px, planted feet's world speed m/s).

``--table``: the clips over a limit that the guard left ``ok`` (unmarked), one line each with the figures above,
then the same figures' percentiles over the clips within the limits (the false-alarm side). ``--summary``: what each
candidate, kept everywhere or only where a rule holds, does to the clips over a limit and the pooled WA-MPJPE.
A diagnosis tool: it does not change what ``refine`` does (docs/benchmark.md, twelfth pass).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, stress_pools, stress_rows, wa_rte  # noqa: E402
from stress_anchor import judged  # noqa: E402
from stress_skate_compose import load_rows, over  # noqa: E402
from stress_skate_solve import camera_travel  # noqa: E402

TAUS = (0.02, 0.05)


def _joints(body, seq) -> np.ndarray:
    from htd_refine.bench.methods import fk

    return np.asarray(fk(body, seq)[0], np.float64)


def _cam(p, R, t) -> np.ndarray:
    """(T,3) world points into camera space through per-frame ``R`` (T,3,3), ``t`` (T,3)."""
    return np.einsum("tij,tj->ti", np.asarray(R, np.float64), p) + np.asarray(t, np.float64)


def along_ray(seq, body, depth_target) -> object:
    """``seq`` with its root moved along its own camera ray so that the root's camera depth (distance from the
    camera centre, m) becomes ``depth_target`` (T,): the root's projection is kept, the world translation changes by
    the camera-space move rotated into the world."""
    R = np.asarray(seq.R_w2c, np.float64)
    c = _cam(_joints(body, seq)[:, 0], R, seq.t_w2c)
    d = np.linalg.norm(c, axis=-1)
    move_c = c * (np.asarray(depth_target, np.float64) / d - 1.0)[:, None]
    t = np.asarray(seq.transl, np.float64) + np.einsum("tji,tj->ti", R, move_c)
    return seq.replace(transl=t.astype(np.asarray(seq.transl).dtype))


def _depths(body, seq):
    R = np.asarray(seq.R_w2c, np.float64)
    return np.linalg.norm(_cam(_joints(body, seq)[:, 0], R, seq.t_w2c), axis=-1)


def depth_targets(d_init, d_ref) -> dict:
    """Per candidate, the root depth (T,) m: the init's profile at the refined mean level (``ray_init``), or the
    refined depth kept within ``±tau`` of that profile in log depth (``ray_tauN``)."""
    base = d_init * float(np.exp(np.mean(np.log(d_ref / d_init))))
    out = {"ray_init": base}
    for tau in TAUS:
        out[f"ray_tau{int(round(tau * 100))}"] = base * np.exp(np.clip(np.log(d_ref / base), -tau, tau))
    return out


def _err_along_axis(pred_root, gt_root, seq) -> float:
    """Share (0–1) of the squared world root error (``pred_root`` rigidly aligned onto ``gt_root``, as RTE aligns)
    that lies along the camera's optical axis (``seq``'s camera, rotated by the same alignment)."""
    from htd_refine.metrics.alignment import apply_similarity, umeyama

    sim = umeyama(pred_root, gt_root, with_scale=False)
    e = gt_root - apply_similarity(pred_root, sim)
    Rs = np.asarray(sim.R, np.float64)
    z = np.einsum("ij,tj->ti", Rs, np.asarray(seq.R_w2c, np.float64)[:, 2, :])  # optical axis, world, aligned
    tot = float((e ** 2).sum())
    return float((np.einsum("ti,ti->t", e, z) ** 2).sum() / tot) if tot > 0 else float("nan")


def depth_split(body, seq_init, seq_ref, g) -> dict:
    """Where the refinement moved the root (camera space, each motion through its own camera) and where each
    motion's world root error lies (module docstring)."""
    ci = _cam(_joints(body, seq_init)[:, 0], seq_init.R_w2c, seq_init.t_w2c)
    cr = _cam(_joints(body, seq_ref)[:, 0], seq_ref.R_w2c, seq_ref.t_w2c)
    di, dr = np.linalg.norm(ci, axis=-1), np.linalg.norm(cr, axis=-1)
    ray = ci / di[:, None]
    move = cr - ci
    along = np.einsum("ti,ti->t", move, ray)
    across = np.linalg.norm(move - along[:, None] * ray, axis=-1)
    lr = np.log(dr / di)
    gt_root = np.asarray(g["joints_world"], np.float64)[:, 0]
    gc = _cam(gt_root, g["R_w2c"], g["t_w2c"])
    dg = np.linalg.norm(gc, axis=-1)
    return {"depth_init_m": float(di.mean()), "depth_ref_m": float(dr.mean()), "depth_true_m": float(dg.mean()),
            "move_along_mean_m": float(along.mean()), "move_along_var_m": float(np.std(along)),
            "move_across_mean_m": float(across.mean()), "logdepth_profile_change": float(np.std(lr - lr.mean())),
            "logdepth_profile_err_init": float(np.std(np.log(di / dg) - np.log(di / dg).mean())),
            "logdepth_profile_err_ref": float(np.std(np.log(dr / dg) - np.log(dr / dg).mean())),
            "gt_path_m": float(np.linalg.norm(np.diff(gt_root, axis=0), axis=-1).sum()),
            "rte_err_along_axis_init": _err_along_axis(_joints(body, seq_init)[:, 0], gt_root, seq_init),
            "rte_err_along_axis_ref": _err_along_axis(_joints(body, seq_ref)[:, 0], gt_root, seq_ref)}


def guard_checks(guard: dict) -> dict:
    """Each figure the guard compared, as (input, result, limit) or the check's own value and threshold
    (:mod:`htd_refine.optim.guard`, :mod:`~htd_refine.optim.guard_uncertain`, :mod:`~htd_refine.optim.guard_path`)."""
    from htd_refine.optim import guard as G

    b = guard.get("input") or {}
    a = ((guard.get("attempts") or [{}])[0]).get("figures") or {}
    s = max(1.0, float(((guard.get("attempts") or [{}])[0]).get("scale", 1.0)))
    out = {}
    for key, tol, slack in (("reprojection_px_mean", G.REPROJ_TOL, G.REPROJ_SLACK_PX),
                            ("reprojection_px_median", G.REPROJ_TOL, G.REPROJ_SLACK_PX),
                            ("velocity_residual_mps", G.VEL_TOL, G.VEL_SLACK_MPS)):
        if b.get(key) is not None:
            out[key] = (b[key], a.get(key), b[key] * (1 + tol) + slack)
    if b.get("jitter") is not None:
        out["jitter"] = (b["jitter"], a.get("jitter"), G.JITTER_FACTOR * b["jitter"] + G.JITTER_SLACK)
    if b.get("root_travel_m") is not None:
        out["root_travel_m"] = (b["root_travel_m"], a.get("root_travel_m"),
                                G.TRAVEL_FACTOR * s * b["root_travel_m"] + G.TRAVEL_SLACK_M)
    out["pose_change_m"] = (0.0, a.get("pose_change_m"), G.POSE_CHANGE_M)
    for name in ("scale_check", "declined_check", "path_check"):
        info = guard.get(name) or {}
        out[name] = {k: v for k, v in info.items() if isinstance(v, (int, float, bool, str))}
    out["status"], out["reason"] = guard.get("status", "off"), str(guard.get("reason", ""))[:200]
    return out


def row_for(seed, gt, kind, scene, source, init, seq, cues, body, cfg) -> dict:
    from htd_refine.bench.task import _gt_dict
    from htd_refine.optim import refine
    from htd_refine.optim.guard_path import on_input_path

    g = _gt_dict(gt, scene)
    res = refine(seq, body, cues, cfg)
    iw, ir = wa_rte(body, seq, g, gt.fps)
    st, info = res.start or {}, res.scale_info or {}
    ev = info.get("evidence") or {}
    r = {"seed": seed, "clip": gt.name, "scene": kind, "source": source, "init": init, "init_wa": iw, "init_rte": ir,
         "frames": int(seq.num_frames), "fps": float(seq.fps), "right": 1.0 / float(seq.meta.get("camera_scale", 1.0)),
         "camera_travel_m": camera_travel(seq), "s": float(res.scale), "scale_method": info.get("method", ""),
         "k": ev.get("keypoint_size_scale"), "vel_scale": ev.get("velocity_scale"),
         "sigma": (ev.get("motion_fit") or {}).get("sigma"), "scale_reason": str(info.get("reason", ""))[:160],
         "start": bool(st.get("applied")), "start_move_m": float(np.linalg.norm(st.get("offset_mean_m") or [0, 0, 0])),
         "start_misfit_rel": st.get("misfit_rel"), "guard": guard_checks(res.guard or {}),
         "init_judged": judged(seq, body, cues), "split": depth_split(body, seq, res.sequence, g)}
    wa, rte = wa_rte(body, res.sequence, g, gt.fps)
    r["default"] = {"wa": wa, "rte": rte, **judged(res.sequence, body, cues)}
    di, dr = _depths(body, seq), _depths(body, res.sequence)
    cands = {name: along_ray(res.sequence, body, t) for name, t in depth_targets(di, dr).items()}
    cands["anchor_w"] = on_input_path(seq, res.sequence)
    for name, cand in cands.items():
        wa, rte = wa_rte(body, cand, g, gt.fps)
        r[name] = {"wa": wa, "rte": rte, **judged(cand, body, cues)}
    return r


def line(r) -> str:
    d, sp, gd = r["default"], r["split"], r["guard"]
    rp = gd.get("reprojection_px_mean", (np.nan, np.nan, np.nan))
    pc = gd.get("path_check") or {}
    return (f"s{r['seed']} {r['init']:7s} {r['scene']}/{r['source']:5s} {r['clip'][:14]:14s} T{r['frames']} "
            f"cam {r['camera_travel_m']:.2f}m right {r['right']:.2f} s {r['s']:.2f} start {int(r['start'])} "
            f"{r['start_move_m']:.2f}m | WA x{d['wa'] / r['init_wa']:.2f} RTE x{d['rte'] / r['init_rte']:.2f} "
            f"(init {r['init_rte']:.1f} %) {gd['status']} | reproj {rp[0]:.1f}->{rp[1]:.1f} (lim {rp[2]:.1f}) "
            f"path {pc.get('path_from_input_pct', float('nan')):.1f} % | depth {sp['depth_init_m']:.2f}->"
            f"{sp['depth_ref_m']:.2f} (true {sp['depth_true_m']:.2f}) prof chg {sp['logdepth_profile_change']:.3f} "
            f"err i/r {sp['logdepth_profile_err_init']:.3f}/{sp['logdepth_profile_err_ref']:.3f} axis-share i/r "
            f"{sp['rte_err_along_axis_init']:.2f}/{sp['rte_err_along_axis_ref']:.2f} | ray_init WA "
            f"x{r['ray_init']['wa'] / r['init_wa']:.2f} RTE x{r['ray_init']['rte'] / r['init_rte']:.2f} "
            f"tau5 RTE x{r['ray_tau5']['rte'] / r['init_rte']:.2f}")


def _paths(rows) -> dict:
    """Clip name → true root path length (m), from the dev pools, for rows made before ``gt_path_m`` was recorded
    (empty without motion capture or when every row has it)."""
    if all("gt_path_m" in r["split"] for r in rows):
        return {}
    import os

    if not os.environ.get("HTD_REFINE_DATA"):
        return {}
    pools = stress_pools()
    if pools is None:
        return {}
    return {g.name: float(np.linalg.norm(np.diff(np.asarray(g.joints)[:, 0], axis=0), axis=-1).sum())
            for g in pools[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    ap.add_argument("--rows", nargs="+", help="JSONs of earlier runs: print them and stop")
    ap.add_argument("--table", action="store_true", help="with --rows: the unmarked clips over a limit, and the rest")
    ap.add_argument("--summary", action="store_true", help="with --rows: the candidates and rules")
    a = ap.parse_args(argv)
    if a.rows:
        from stress_root_depth_table import mark_sweep, summary, table

        rows = load_rows(a.rows)
        if a.table:
            print(table(rows, _paths(rows)))
        else:
            print(summary(rows) + "\n" + mark_sweep(rows) if a.summary else "\n".join(line(r) for r in rows))
        return 0
    rows = stress_rows(a.seed, lambda case, cfg: row_for(a.seed, *case[1:], cfg), line)
    if rows is None:
        return 2
    print(f"{len(rows)} tasks")
    return finish(rows, a.json)


__all__ = ["along_ray", "depth_split", "depth_targets", "guard_checks", "over"]

if __name__ == "__main__":
    sys.exit(main())
