"""Is the refined world physically plausible under each candidate layout scale? (issue 25, seventh pass)

    PYTHONPATH=src python benchmarks/stress_plausibility.py --seed 0 --from main_s0.json [--json pl0.json]

For every task of the stress benchmark (``htd-refine bench --max-frames 45 --offsets 0.3,1.5 --slam-scales
0.5,2``; :func:`scale_candidates.stress_cases`), the default refinement's scale decision before the solve
(:func:`scale_candidates.presolve`) and, on the init, what physics says of each candidate scale s (1, keypoint
size k, image motion σ, the velocity estimate v, the applied s, and, for reference only, the right one): a
layout rescaled by s about the first camera moves the pelvis to ``C0 + s (p − C0)`` and leaves the limbs
metric, so a planted foot slides by ``s Δp + Δl`` (Δl: the foot's displacement relative to the pelvis).

* ``skate``: the robust (Geman–McClure) mean speed (m/s) of the stance foot over 4-frame windows; the stance
  foot is chosen without the scale (the lower foot, by its height relative to the pelvis);
* ``s_fs``: the scale that minimises it (grid search, ×0.5–2), with the cost's relative rise ×1.25 away from
  its minimum (``fs_curv``: how well the foot path determines it; a person standing still leaves it flat);
* ``h_drift``: the spread (m, std over stance frames) of the planted foot's world height under s (the ground
  is a plane of constant y): a wrong scale about a camera that moves vertically tilts it.

Joined with the per-clip ratios refined / init of a bench JSON of the same seed (``--from``). The summary
counts, among the tasks with a scale applied and the tasks over a limit, how often the candidate with the
lower ``skate`` is the one nearer the right scale. A diagnosis tool: it does not change what ``refine`` does.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scale_candidates import finish, presolve, stress_config, stress_pools, stress_with_records  # noqa: E402
from stress_skate_compose import load_rows  # noqa: E402

GRID = np.exp(np.linspace(np.log(0.5), np.log(2.0), 121))
WINDOW = 4  # frames
GM_SPEED = 0.3  # m/s: the Geman–McClure scale of a stance foot's speed (swing feet move at 2–4 m/s)
STANCE_MARGIN_M = 0.03  # the stance foot is lower than the other by at least this, or both count


def foot_terms(joints, feet, C0):
    """(Δp, Δl, stance weights, p − C0, foot points relative to the pelvis, stance) over ``WINDOW``-frame windows.

    The four foot points (toes, heels) each: a point is planted in a frame where it is within
    ``STANCE_MARGIN_M`` of the lowest of the four (heights relative to the pelvis, so the choice does not
    depend on the scale), in a window where it is planted in every frame."""
    p = joints[:, 0]
    rel = feet - p[:, None]  # (T,4,3)
    h = rel[..., 1]
    stance = h - h.min(1, keepdims=True) < STANCE_MARGIN_M  # (T,4)
    d = WINDOW
    st = stance[:-d] & stance[d:]
    for k in range(1, d):
        st &= stance[k:k - d]
    dp = p[d:] - p[:-d]
    dl = rel[d:] - rel[:-d]
    return dp, dl, st.astype(float), p - C0, rel, stance


def skate_cost(s, dp, dl, w, fps):
    """Geman–McClure mean of the stance foot speed (m/s) under scale s (array of s or a float)."""
    s = np.atleast_1d(np.asarray(s, float))
    r = np.linalg.norm(s[:, None, None, None] * dp[None, :, None] + dl[None], axis=-1) * fps / WINDOW  # (S,T',4)
    rho = r ** 2 / (r ** 2 + GM_SPEED ** 2)
    return (rho * w[None]).sum((1, 2)) / max(w.sum(), 1e-9)


def robust_speed(c):
    """The Geman–McClure mean back to a speed (m/s)."""
    c = np.clip(c, 0, 0.999999)
    return GM_SPEED * np.sqrt(c / (1 - c))


def height_spread(s, pc0, rel, stance, C0):
    """Std (m) of the planted feet's world height under s."""
    h = C0[1] + s * pc0[:, None, 1] + rel[..., 1]  # (T,4)
    v = h[stance]
    return float(v.std()) if v.size > 2 else float("nan")


def plausibility(seq, body):
    """The physics of every scale on the grid for one init: (cost over GRID, terms)."""
    from htd_refine.bench.methods import fk
    from htd_refine.conventions import camera_centres

    joints, feet = fk(body, seq)
    C0 = camera_centres(np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64))[0]
    dp, dl, w, pc0, rel, stance = foot_terms(joints, feet, C0)
    return skate_cost(GRID, dp, dl, w, float(seq.fps)), (dp, dl, w, pc0, rel, stance, C0, float(seq.fps))


def cue_stance_terms(seq, body, cues):
    """(a, b, D̂, stance weights) of the planted ankles against the velocity cue, over ``WINDOW``-frame windows.

    A planted ankle is a static world point. Under a layout scale s its camera-space displacement from frame t
    to t + w is ``s b + a`` with ``b = R_{t+w} (p_t − C_{t+w}) − R_t (p_t − C_t)`` (the camera's own motion,
    and its rotation about the pelvis' depth) and ``a = (R_{t+w} − R_t) l_t`` (l: the ankle relative to the
    pelvis); the cue's displacement ``D̂ = Σ v̂ / fps`` is metric. The planted ankle is chosen without the scale
    (the lower one relative to the pelvis, both within ``STANCE_MARGIN_M``)."""
    from htd_refine.body import pose_sequence
    from htd_refine.conventions import camera_centres

    o = pose_sequence(body, seq)
    J = o.joints.double().cpu().numpy()
    A = o.coco17.double().cpu().numpy()[:, [15, 16]]
    p = J[:, 0]
    R = np.asarray(seq.R_w2c, np.float64)
    C = camera_centres(R, np.asarray(seq.t_w2c, np.float64))
    v = np.asarray(cues.vel, np.float64)[:, [15, 16]]
    conf = np.ones(v.shape[:2]) if cues.vel_conf is None else np.asarray(cues.vel_conf, np.float64)[:, [15, 16]]
    d, T = WINDOW, p.shape[0]
    rel = A - p[:, None]
    h = rel[..., 1]
    stance = h - h.min(1, keepdims=True) < STANCE_MARGIN_M
    fps = float(seq.fps)
    a, b, Dh, w = [], [], [], []
    for t in range(1, T - d):  # frame 0 has no velocity
        t2 = t + d
        bb = R[t2] @ (p[t] - C[t2]) - R[t] @ (p[t] - C[t])
        for j in range(2):
            vv = v[t + 1:t2 + 1, j]
            ok = np.isfinite(vv).all() and stance[t:t2 + 1, j].all()
            a.append((R[t2] - R[t]) @ rel[t, j])
            b.append(bb)
            Dh.append(np.nan_to_num(vv).sum(0) / fps)
            w.append(float(ok) * float(np.nanmin(conf[t + 1:t2 + 1, j])) if ok else 0.0)
    return np.array(a), np.array(b), np.array(Dh), np.array(w), fps


def cue_stance_cost(s, a, b, Dh, w, fps):
    """Geman–McClure mean of the planted ankles' speed misfit (m/s) against the cue under scale s."""
    s = np.atleast_1d(np.asarray(s, float))
    r = np.linalg.norm(Dh[None] - a[None] - s[:, None, None] * b[None], axis=-1) * fps / WINDOW
    rho = r ** 2 / (r ** 2 + GM_SPEED ** 2)
    return (rho * w[None]).sum(1) / max(w.sum(), 1e-9)


def _row(seq, body, st, pc, cues) -> dict:
    sr = st.scale_res
    ev = sr.evidence
    fit = ev.get("motion_fit") or {}
    right = 1.0 / float(seq.meta.get("camera_scale", 1.0))
    k = ev.get("keypoint_size_scale", sr.raw_scale if sr.method == "keypoint size" else None)
    cands = {"one": 1.0, "k": k, "sigma": fit.get("sigma"), "v": ev.get("velocity_scale"), "applied": float(sr.scale),
             "right": right}
    cost, (dp, dl, w, pc0, rel, stance, C0, fps) = plausibility(seq, body)
    i = int(np.argmin(cost))
    s_fs = float(GRID[i])
    c_min = float(cost[i])
    c_off = float(skate_cost([s_fs * 1.25, s_fs / 1.25], dp, dl, w, fps).mean())
    r = {"right": right, "s": float(sr.scale), "method": sr.method, "reason": sr.reason, "s_fs": s_fs,
         "fs_curv": (c_off - c_min) / max(c_min, 1e-9), "stance_windows": float(w.sum()),
         "pelvis_travel_m": float(np.linalg.norm(pc0[-1] - pc0[0])),
         "camera_travel_m": ev.get("camera_travel_m"), "sigma_se": fit.get("se")}
    for name, s in cands.items():
        ok = s is not None and s == s and s > 0
        r[f"skate_{name}"] = float(robust_speed(skate_cost(s, dp, dl, w, fps))[0]) if ok else None
        r[f"h_{name}"] = height_spread(s, pc0, rel, stance, C0) if ok else None
        r[f"cand_{name}"] = float(s) if ok else None
    ca, cb, cD, cw, _ = cue_stance_terms(seq, body, cues)
    cc = cue_stance_cost(GRID, ca, cb, cD, cw, fps)
    j = int(np.argmin(cc))
    r["s_cue"] = float(GRID[j])
    r["cue_curv"] = float((cue_stance_cost([GRID[j] * 1.25, GRID[j] / 1.25], ca, cb, cD, cw, fps).mean() - cc[j])
                          / max(cc[j], 1e-9))
    r["cue_b_mps"] = float(np.sqrt((np.square(cb).sum(-1) * cw).sum() / max(cw.sum(), 1e-9)) * fps / WINDOW)
    for name, sv in cands.items():
        ok = sv is not None and sv == sv and sv > 0
        r[f"cue_{name}"] = float(robust_speed(cue_stance_cost(sv, ca, cb, cD, cw, fps))[0]) if ok else None
    m = pc["metrics"]
    a, i0 = m["htd_refine"], m["init"]
    r["wa_ratio"] = a["wa_mpjpe"] / i0["wa_mpjpe"]
    r["rte_ratio"] = (a["rte"] or 0.0) / (i0["rte"] or float("inf"))
    return r


def _f(x, fmt="{:.2f}") -> str:
    return "–" if x is None or x != x else fmt.format(x)


def summary(rows) -> str:
    """Per selection: the median |log| error to the right scale of the applied s, s_fs and s_cue, and how often
    the lower foot skate / cue misfit picks the nearer of (applied, 1)."""
    from htd_refine.bench.worst import LIMITS

    lines = []
    scaled = [r for r in rows if r["s"] != 1.0]
    over = [r for r in rows if r["wa_ratio"] > LIMITS["wa_mpjpe"] or r["rte_ratio"] > LIMITS["rte"]]
    moving = [r for r in rows if (r["camera_travel_m"] or 0.0) >= 0.05]
    for name, sel in (("scale applied", scaled), ("over a limit", over), ("moving camera", moving), ("all", rows)):
        if not sel:
            continue
        err = {k: np.median([abs(np.log(r[k] / r["right"])) for r in sel]) for k in ("s", "s_fs", "s_cue")}
        sc = [r for r in sel if r["s"] != 1.0]
        nearer = [abs(np.log(r["s"] / r["right"])) < abs(np.log(r["right"])) for r in sc]
        picks = {k: sum((r[f"{k}_applied"] < r[f"{k}_one"]) == n for r, n in zip(sc, nearer))
                 for k in ("skate", "cue", "h")}
        off = [r for r in sel if abs(np.log(r["right"])) > 0.1]
        right = {k: sum(r[f"{k}_right"] < r[f"{k}_one"] for r in off) for k in ("skate", "cue", "h")}
        lines.append(f"{name}: {len(sel)} tasks; median |log| error to the right scale: applied {err['s']:.3f}, s_fs "
                     f"{err['s_fs']:.3f}, s_cue {err['s_cue']:.3f}; of {len(sc)} with a scale (applied nearer in "
                     f"{sum(nearer)}), the lower skate / cue misfit / height spread picks the nearer of (applied, 1) "
                     f"in {picks['skate']} / {picks['cue']} / {picks['h']}; of {len(off)} with a layout >= 10 % off, "
                     f"the right scale scores better than 1 in {right['skate']} / {right['cue']} / {right['h']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--from", dest="src", help="bench JSON of the same seed (per-clip ratios)")
    ap.add_argument("--json")
    ap.add_argument("--summary", nargs="+", help="only the summary of these JSONs (of --json), pooled")
    a = ap.parse_args(argv)
    if a.summary:
        print(summary(load_rows(a.summary)))
        return 0
    if not a.src:
        ap.error("--from is required")
    from htd_refine.bench.worst import clip_ratios, over_limits

    pools = stress_pools()
    if pools is None:
        return 2
    cfg = stress_config()
    rows = []
    for (_, gt, kind, _scene, source, init, seq, cues, body), pc in stress_with_records(a.seed, a.src, pools):
        st = presolve(seq, body, cues, cfg)
        r = {"clip": gt.name, "scene": kind, "source": source, "init": init, **_row(seq, body, st, pc, cues),
             "over": over_limits(clip_ratios(pc))}
        rows.append(r)
        print(f"{init:7s} {kind}/{source:5s} {gt.name[:14]:14s} {'OVER' if r['over'] else '    '} right "
              f"{r['right']:.2f} s {r['s']:.2f} k {_f(r['cand_k'])} sig {_f(r['cand_sigma'])} v {_f(r['cand_v'])} | "
              f"s_fs {r['s_fs']:.2f} curv {r['fs_curv']:.2f} n {r['stance_windows']:.0f} | skate 1 "
              f"{_f(r['skate_one'])} s {_f(r['skate_applied'])} right {_f(r['skate_right'])} | h 1 "
              f"{_f(r['h_one'], '{:.3f}')} s {_f(r['h_applied'], '{:.3f}')} right {_f(r['h_right'], '{:.3f}')} | "
              f"cue s {r['s_cue']:.2f} curv {r['cue_curv']:.2f} b {r['cue_b_mps']:.2f} m/s 1 {_f(r['cue_one'])} s "
              f"{_f(r['cue_applied'])} right {_f(r['cue_right'])} | WA x{r['wa_ratio']:.2f} RTE x{r['rte_ratio']:.2f}",
              flush=True)
    print(summary(rows))
    return finish(rows, a.json)


if __name__ == "__main__":
    sys.exit(main())
