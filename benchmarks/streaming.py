"""Streaming refinement vs offline refinement on the dev benchmark pool (same inits, same cues).

    PYTHONPATH=src python benchmarks/streaming.py --json /tmp/streaming.json
    PYTHONPATH=src python benchmarks/streaming.py --max-clips 4 --max-frames 300 --latency 1.0

For every dev-pool test clip (``htd-refine bench``'s default subsets, loaded and retargeted by
its own machinery: :func:`htd_refine.commands.bench.load_pools`), both scene kinds (static
RICH-like, moving EMDB-like camera) and the TRAM-like and GVHMR-like simulated inits, with the
benchmark's simulated cues (:func:`htd_refine.bench.runner.make_cues`, PCE ranges from the
training pool):

* ``offline``: :func:`htd_refine.optim.refine` on the whole clip (``--offline-solver``, default lm);
* ``stream``: :func:`htd_refine.optim.stream_replay.replay` with ``--latency`` (default 1 s), the lm solver.

Printed and written: MPJAE, WA-MPJPE, FS (and the other metrics) pooled over clips as the
benchmark does, stream / offline ratios (target: within 10 %), jitter at window seams vs window
interiors (per-frame jitter of the streamed world joints; a seam is every third difference
that straddles the first frame of a new window; target: seams ≤ 1.1 × interiors), the latency
of every streamed frame (must equal ``round(latency·fps)`` frames exactly), and the compute per
frame (window solves; CPU time of the one torch thread, and wall) next to the 33 ms budget at
30 fps. One extra replay per scene with ``cues="pva"`` (PVA-Net run on every window from the
simulated 2D keypoints) gives the per-frame cost including PVA-Net.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

#: (module, qualified name, label) of the window-solve stages ``--stages`` times (CPU, inclusive)
STREAM_STAGES = [
    ("htd_refine.optim.streaming", "StreamingRefiner._solve", "window solves (all)"),
    ("htd_refine.optim.refine", "optimise", "  LM solve"),
    ("htd_refine.optim.refine", "postprocess_stage", "  contact post-processing"),
    ("htd_refine.optim.postproc", "contact_ik", "    of which the contact IK"),
    ("htd_refine.optim.preprocess", "Stage.evaluate", "  energy terms for the report (3 per window)"),
    ("htd_refine.optim.blocktri_cpu", "CPUBlockTri.factor", "  factorisations (LM + IK)"),
    ("htd_refine.body.skeleton", "SkeletonBody.forward", "  body forward passes (inside the above)"),
]


def _stage_timers():
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from refine_stages import _wrap

    acc, cnt = collections.defaultdict(float), collections.Counter()
    for module, qual, _ in STREAM_STAGES:
        _wrap(acc, cnt, module, qual)
    return acc, cnt


def _print_stages(acc, cnt, frames: int) -> None:
    print(f"window solves by stage (CPU ms per streamed frame, {frames} frames; process time, inclusive):")
    for module, qual, label in STREAM_STAGES:
        k = (qual, module)
        print(f"  {label:52s} {1e3 * acc[k] / max(frames, 1):6.2f}  ({cnt[k]} calls)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mocap", type=Path, default=None, help="motion-capture root (default: <data>/mocap)")
    ap.add_argument("--max-clips", type=int, default=4)
    ap.add_argument("--train-clips", type=int, default=4)
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--inits", default="tram,gvhmr")
    ap.add_argument("--scenes", default="static,moving")
    ap.add_argument("--latency", type=float, default=1.0)
    ap.add_argument("--hop", type=int, default=None)
    ap.add_argument("--context", type=int, default=8)
    ap.add_argument("--window-ftol", type=float, default=None,
                    help="each window's LM stopping tolerance (default: StreamingRefiner's WINDOW_FTOL)")
    ap.add_argument("--offline-solver", default="lm", choices=("lm", "adam"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--camera-source", default="roots", choices=("roots", "exact", "slam"),
                    help="camera the init carries (bench: roots = recovered from the init's roots; slam = drift and a "
                         "layout scale error, which the scale calibration must undo)")
    ap.add_argument("--no-recalibrate", action="store_true",
                    help="no second scale calibration at SCALE_LONG_CLIP_S (StreamingRefiner(recalibrate=False))")
    ap.add_argument("--no-pva-timing", action="store_true")
    ap.add_argument("--stages", action="store_true",
                    help="also print the window solves' CPU by stage (ms per streamed frame, inclusive timers)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from htd_refine.bench.runner import (
        BenchConfig,
        _fk,
        _gt_dict,
        _pred,
        cue_ranges,
        make_cues,
        make_scene_for,
        simulate_init,
    )
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.commands.bench import dev_pools
    from htd_refine.data import data_dir
    from htd_refine.metrics import METRIC_KEYS, aggregate, evaluate_motion, jitter
    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim.stream_replay import replay

    stage_acc, stage_cnt = (_stage_timers() if a.stages else (None, None))
    stream_acc, stream_cnt = collections.defaultdict(float), collections.Counter()
    mocap = a.mocap or data_dir() / "mocap"
    if not mocap.is_dir():
        print(f"no motion capture under {mocap} (set HTD_REFINE_DATA or --mocap)", file=sys.stderr)
        return 2
    t_load = time.perf_counter()
    test, train = dev_pools(mocap, a.max_clips, a.train_clips, a.max_frames)
    print(
        f"{len(test)} test clips, {len(train)} training clips ({time.perf_counter() - t_load:.0f} s to load)",
        flush=True,
    )
    inits, scenes = a.inits.split(","), a.scenes.split(",")
    cfg = BenchConfig(scenes=scenes, inits=inits, seed=a.seed, cues="sim", progress=False)
    body = SkeletonBody(family=test[0].family)
    with torch.no_grad():
        ranges = cue_ranges(train, cfg) if train else None
    scfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    wkw = {} if a.window_ftol is None else {"window_ftol": a.window_ftol}
    if a.no_recalibrate:
        wkw["recalibrate"] = False
    ocfg = RefineConfig(solver=SolverConfig(method=a.offline_solver), progress=False)
    per = {}  # (init, scene) -> method -> metric -> list of per-frame arrays
    seam = {}  # (init, scene) -> {"seam": [...], "interior": [...], "offline_seam": [...], "offline_interior": [...]}
    lat_err, compute, rows = [], {"cpu_s": 0.0, "wall_s": 0.0, "frames": 0}, []
    offline_cost = {"wall_s": 0.0, "frames": 0}
    D = None
    for ci, gt in enumerate(test):
        for kind in scenes:
            scene = make_scene_for(gt, kind, cfg.seed, ci)
            for init in inits:
                init_seq = simulate_init(gt, scene, init, cfg.seed, ci, body, source=a.camera_source)
                cues = make_cues(gt, scene, init_seq, cfg, ci, ranges)
                g = _gt_dict(gt, scene)
                t0 = time.perf_counter()
                off = refine(init_seq, body, cues, ocfg)
                offline_cost["wall_s"] += time.perf_counter() - t0
                offline_cost["frames"] += gt.num_frames
                before = None if stage_acc is None else (dict(stage_acc), dict(stage_cnt))
                stream, sr = replay(init_seq, body, cues, scfg, a.latency, hop=a.hop, context=a.context, **wkw)
                if before is not None:  # the stream's share only (the offline refine above runs the same functions)
                    for k in list(stage_acc):
                        stream_acc[k] += stage_acc[k] - before[0].get(k, 0.0)
                        stream_cnt[k] += stage_cnt[k] - before[1].get(k, 0)
                D = sr.latency_frames
                T = gt.num_frames
                delays = np.asarray(sr.stats.emitted_after[:T - D]) - 1 - np.arange(T - D)
                lat_err.append(int(np.abs(delays - D).max()) if len(delays) else 0)
                st = sr.stats.as_dict()
                compute["cpu_s"] += st["solve_cpu_s_total"]
                compute["wall_s"] += st["solve_wall_s_total"]
                compute["frames"] += T
                key = f"{init}/{kind}"
                d = per.setdefault(key, {})
                jo = None
                for m, s in (("init", init_seq), ("offline", off.sequence), ("stream", stream)):
                    j, f = _fk(body, s)
                    ev = evaluate_motion(_pred(j, f, s), g, fps=gt.fps)
                    for k in METRIC_KEYS:
                        d.setdefault(m, {}).setdefault(k, []).append(np.asarray(ev.per_frame[k], np.float64))
                    if m == "offline":
                        jo = j
                    if m == "stream":
                        js = j
                pj, po = jitter(js, gt.fps, per_frame=True), jitter(jo, gt.fps, per_frame=True)
                mask = np.zeros(len(pj), bool)
                for s0 in sr.stats.seams[1:]:
                    mask[max(0, s0 - 3):s0] = True
                e = seam.setdefault(key, {"seam": [], "interior": [], "offline_seam": [], "offline_interior": [],
                                          "rescale": [], "offline_rescale": []})
                rs = st.get("rescale") or {}
                if rs and rs["scale"] != st["scale_first_window"]:  # third differences from 3 before the switch
                    r0 = rs["frame"]  # to the ramp's end (the frames whose layout the second calibration moved)
                    e["rescale"].append(pj[max(0, r0 - 3):r0 + rs["ramp_frames"]])
                    e["offline_rescale"].append(po[max(0, r0 - 3):r0 + rs["ramp_frames"]])
                e["seam"].append(pj[mask])
                e["interior"].append(pj[~mask])
                e["offline_seam"].append(po[mask])
                e["offline_interior"].append(po[~mask])
                rows.append({"clip": gt.name, "init": init, "scene": kind, "frames": T, "solves": st["solves"],
                             "ms_per_frame_cpu": st["compute_ms_per_frame_cpu"], "scale_stream": st["scale"],
                             "scale_offline": float(off.scale), "latency_error_frames": lat_err[-1],
                             "scale_first_window": st["scale_first_window"], "rescale": st.get("rescale"),
                             "rescale_cpu_s": st["rescale_cpu_s"]})
                print(
                    f"{gt.name} {kind} {init}: {T} frames, {st['solves']} windows, "
                    f"{st['compute_ms_per_frame_cpu']:.1f} ms/frame CPU, scale {st['scale_first_window']:.3f} -> "
                    f"{st['scale']:.3f} from frame {rs.get('frame', '-')} (offline {off.scale:.3f})",
                    flush=True,
                )

    out = {
        "camera_source": a.camera_source,
        "latency_s": a.latency,
        "latency_frames": D,
        "hop": sr.hop,
        "context": sr.context,
        "offline_solver": a.offline_solver,
        "clips": [g.name for g in test],
        "per_task": rows,
        "groups": {},
    }
    print(f"\nlatency {a.latency} s = {D} frames; max |delay - {D}| over every streamed frame: {max(lat_err)} frames")
    hdr = f"{'init/scene':<16} {'method':<8} " + " ".join(
        f"{k:>9}" for k in ("mpjae", "wa_mpjpe", "fs", "jitter", "pa_mpjpe")
    )
    print(hdr)
    for key, d in per.items():
        grp = {m: {k: float(aggregate(v[k])) for k in METRIC_KEYS} for m, v in d.items()}
        e = seam[key]
        sj = {k: float(np.mean(np.concatenate(v))) if v else None for k, v in e.items()}
        grp["seams"] = {**sj, "stream_seam_over_interior": sj["seam"] / sj["interior"],
                        "offline_seam_over_interior": sj["offline_seam"] / sj["offline_interior"],
                        "stream_rescale_over_interior": (None if sj["rescale"] is None
                                                         else sj["rescale"] / sj["interior"]),
                        "offline_rescale_over_interior": (None if sj["offline_rescale"] is None
                                                          else sj["offline_rescale"] / sj["offline_interior"])}
        grp["stream_over_offline"] = {k: grp["stream"][k] / grp["offline"][k] if grp["offline"][k] else None
                                      for k in ("mpjae", "wa_mpjpe", "fs", "jitter")}
        out["groups"][key] = grp
        for m in ("init", "offline", "stream"):
            print(
                f"{key:<16} {m:<8} "
                + " ".join(f"{grp[m][k]:9.3f}" for k in ("mpjae", "wa_mpjpe", "fs", "jitter", "pa_mpjpe"))
            )
        r = grp["stream_over_offline"]
        print(f"{key:<16} ratio    " + " ".join(f"{r[k]:9.3f}" for k in ("mpjae", "wa_mpjpe", "fs", "jitter"))
              + f"   seams/interior: stream {grp['seams']['stream_seam_over_interior']:.3f}, "
              f"offline {grp['seams']['offline_seam_over_interior']:.3f}"
              + ("" if sj["rescale"] is None else f"; rescale ramp/interior: stream "
                 f"{grp['seams']['stream_rescale_over_interior']:.3f}, offline "
                 f"{grp['seams']['offline_rescale_over_interior']:.3f}"))
    ms_cpu = 1e3 * compute["cpu_s"] / compute["frames"]
    ms_wall = 1e3 * compute["wall_s"] / compute["frames"]
    out["compute_ms_per_frame"] = {"cpu": ms_cpu, "wall": ms_wall, "budget_30fps": 1e3 / 30,
                                   "offline_wall_ms_per_frame": 1e3 * offline_cost["wall_s"] / offline_cost["frames"]}
    print(f"compute per frame (sim cues, window solves and the second calibration): {ms_cpu:.1f} ms CPU, {ms_wall:.1f} "
          "ms wall; budget 33.3 ms at 30 fps")
    rc = [r["rescale_cpu_s"] for r in rows if r["rescale"]]
    if rc:
        print(f"second scale calibration (one push each): {1e3 * np.mean(rc):.0f} ms CPU mean, {1e3 * max(rc):.0f} max")
    if stage_acc is not None:
        _print_stages(stream_acc, stream_cnt, compute["frames"])
    if not a.no_pva_timing:
        gt = test[0]
        pva = {}
        for kind in scenes:
            scene = make_scene_for(gt, kind, cfg.seed, 0)
            init_seq = simulate_init(gt, scene, inits[0], cfg.seed, 0, body, source=a.camera_source)
            cues = make_cues(gt, scene, init_seq, cfg, 0, ranges)
            s = init_seq.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf)
            c0, w0 = time.thread_time(), time.perf_counter()
            _, sr2 = replay(s, body, "pva", scfg, a.latency, hop=a.hop, context=a.context, **wkw)
            pva[kind] = {"cpu_ms_per_frame": 1e3 * (time.thread_time() - c0) / s.num_frames,
                         "wall_ms_per_frame": 1e3 * (time.perf_counter() - w0) / s.num_frames,
                         "pva_wall_ms_per_frame": 1e3 * sr2.stats.pva_wall_s / s.num_frames}
            print(f"with PVA-Net per window ({gt.name}, {kind}): {pva[kind]['cpu_ms_per_frame']:.1f} ms/frame CPU "
                  f"({pva[kind]['pva_wall_ms_per_frame']:.1f} ms of it PVA-Net, wall), "
                  f"{pva[kind]['wall_ms_per_frame']:.1f} ms wall", flush=True)
        out["compute_with_pva"] = pva
    out["loadavg"] = os.getloadavg()
    print(f"loadavg {out['loadavg']} on {os.cpu_count()} CPUs")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
