"""The soft contact term's cost on clips with hardly a planted frame (issue 21, round 8b), one refine per process.

The inputs: issue 22's 1,000-frame walk (``benchmarks/long_refine.write_inputs``, ``e2e_ab.py``'s input) and, with
``--demo``, the README's demo walk (``htd-refine demo``'s simulation, its ``init.npz`` and ``cues.npz``). Each
repeat runs ``htd-refine refine IN -o OUT --contact-energy on --threads 1 --quiet`` (default options otherwise)
once per setting, the settings alternating so all see the same load; a setting (``feet_contact_energy.py``'s
syntax, e.g. ``on@ground_min_planted=0.01``; ``off``: ``--contact-energy off``) replaces
``ContactEnergyConfig.on()`` in the child process. Prints every run (CPU = user + system, wall, peak RSS, from
``long_refine.timed``), the medians and the term's ground info (fitted points, rms, planted foot-frames, whether
the ground part ran). Nothing is asserted (figures of a shared machine).

    PYTHONPATH=src python benchmarks/feet_walk_cost.py [--frames 1000] [--repeats 3] [--demo]
                                                       [--settings off,on,on@ground_min_planted=0.01]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def child(spec: str, argv: list) -> int:
    """``htd-refine refine`` with ``ContactEnergyConfig.on()`` replaced by ``spec``; the term's info to stderr."""
    from feet_contact_energy import setting

    from htd_refine.cli import main as cli_main
    from htd_refine.optim import energy_contact as ec

    cfg = setting(spec)
    ec.ContactEnergyConfig.on = classmethod(lambda cls, **kw: cfg)
    seen = _watch()
    rc = cli_main(argv)
    print("TERM " + json.dumps(seen[-1] if seen else None))
    return rc


def demo_walk(specs: list, repeats: int) -> None:
    """The README demo's walk (``htd-refine demo``'s defaults: 240 frames, moving camera, TRAM-like, seed 0) refined
    in this process with each setting (CPU s of ``refine``, the least of ``repeats``) and the demo's metrics."""
    import time
    from dataclasses import replace

    import numpy as np
    import torch
    from feet_contact_energy import setting

    from htd_refine.bench.cues_sim import simulate_cues
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.bench.scenes import make_scene
    from htd_refine.bench.simulate import MODELS, simulate
    from htd_refine.body import SkeletonBody
    from htd_refine.commands.demo import metrics_inputs
    from htd_refine.metrics import compute_motion_metrics
    from htd_refine.optim import RefineConfig, SolverConfig, refine

    torch.set_num_threads(1)
    fps, rng = 30.0, np.random.default_rng(0)
    body = SkeletonBody("smplx")
    gt = gt_from_params(body, *synthetic_walk_params(240, fps, rng), fps=fps, name="demo-walk")
    scene = make_scene("moving", gt.joints[:, 0], gt.coco17, fps, rng)
    gt_m = metrics_inputs(body, gt.to_sequence(scene.R_w2c, scene.t_w2c, scene.K, scene.image_size))
    init = simulate(gt, scene, MODELS["tram"](), rng, body=body)
    cues, _ = simulate_cues(gt, scene, rng)
    init = init.replace(kp2d=cues.kp2d, kp2d_conf=cues.kp2d_conf)
    print("README demo walk (240 frames): setting | refine CPU s (least) | jitter | FS | WA-MPJPE | term")
    for s in specs:
        rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
        rc = replace(rc, energy=replace(rc.energy, contact=setting(s)))
        cpu, seen = [], _watch()
        for _ in range(repeats):
            c0 = time.process_time()
            res = refine(init, body, cues, rc)
            cpu.append(time.process_time() - c0)
        m = compute_motion_metrics(metrics_inputs(body, res.sequence), gt_m, fps=fps)
        print(f"{s} | {min(cpu):.2f} | {m['jitter']:.2f} | {m['fs']:.2f} | {m['wa_mpjpe']:.2f} | "
              f"{seen[-1] if seen else None}", flush=True)


def _watch() -> list:
    """The term's ground info of each ``contact_probability`` call from now on (appended to the list returned)."""
    from htd_refine.optim import energy_contact as ec

    inner = getattr(ec.contact_probability, "inner", ec.contact_probability)
    seen = []

    def wrapped(*a, **kw):
        out = inner(*a, **kw)
        seen.append({k: out[2].get(k) for k in ("used", "points", "rms_m", "planted_foot_frames", "why")}
                    | {"mean_p": round(float(out[0].mean()), 4)})
        return out

    wrapped.inner = inner
    ec.contact_probability = wrapped
    return seen


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        return child(sys.argv[2], sys.argv[3:])
    from long_refine import timed, write_inputs

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settings", default="off,on,on@ground_min_planted=0.01")
    ap.add_argument("--demo", action="store_true", help="the README demo's walk instead (in this process)")
    a = ap.parse_args()
    specs = a.settings.split(",")
    if a.demo:
        demo_walk(specs, a.repeats)
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="walk_cost_"))
    src, gt = write_inputs(a.frames, tmp / "in")
    print(f"load {os.getloadavg()[0]:.1f}; {a.frames:,}-frame walk, 1 thread, {a.repeats} repeats")
    runs = {s: [] for s in specs}
    for r in range(a.repeats):
        for s in specs:
            flag = "off" if s == "off" else "on"
            cmd = [sys.executable, __file__, "--child", "on" if s == "off" else s, "refine", str(src), "-o",
                   str(tmp / f"out_{len(runs[s])}_{specs.index(s)}.npz"), "--contact-energy", flag, "--threads", "1",
                   "--quiet"]
            t = timed(cmd)
            t["term"] = next((ln[5:] for ln in t["stdout"].splitlines() if ln.startswith("TERM ")), None)
            runs[s].append(t)
            print(f"{r} {s}: cpu {t['cpu_s']} s, wall {t['wall_s']} s, rss {t['peak_rss_mb']} MB, "
                  f"load {t['load_before']}; term {t.get('term')}", flush=True)
    print("| setting | CPU s (median) | wall s (median) | / off (CPU) |")
    print("|---|---|---|---|")
    base = statistics.median(x["cpu_s"] for x in runs[specs[0]])
    for s in specs:
        c = statistics.median(x["cpu_s"] for x in runs[s])
        w = statistics.median(x["wall_s"] for x in runs[s])
        print(f"| {s} | {c:.2f} | {w:.2f} | {c / base:.2f} |")
    print(f"load after {os.getloadavg()[0]:.1f}")
    _accuracy(specs, tmp, gt)
    return 0


def _accuracy(specs: list, tmp: Path, gt: Path) -> None:
    """``htd-refine eval`` of each setting's first output against the walk's clean motion."""
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1"}
    cols = ("wa_mpjpe", "jitter", "fs", "pen_depth", "pen_freq", "contact_height", "mpjae")
    print("| setting | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for j, s in enumerate(specs):
        out = tmp / f"eval_{j}.json"
        subprocess.run([sys.executable, "-m", "htd_refine", "eval", "--pred", str(tmp / f"out_0_{j}.npz"), "--gt",
                        str(gt), "--json", str(out)], check=True, env=env, capture_output=True)
        m = json.loads(out.read_text())
        m = m.get("metrics", m)
        print(f"| {s} | " + " | ".join(f"{m[c]:.2f}" if isinstance(m.get(c), (int, float)) else "-" for c in cols)
              + " |")


if __name__ == "__main__":
    sys.exit(main())
