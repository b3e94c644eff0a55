"""PVA-Net cues on the real GVHMR demos: does the cue's own speed find the foot contacts?

No ground truth exists for these videos. The subject stands (little root motion), so a good
velocity cue says the ankles are slow (< ξ_v = 0.1 m/s, the contact threshold of E_C) on
most frames. Printed per demo: the share of frames whose ankle cue speed is below ξ_v
("cue-slow"), the same for GVHMR's own camera-space ankles ("init-slow", the backward
difference of the HMR output), the overlap, and the cue's median ankle / all-joint speed
against the init's. Usage:

    python benchmarks/pva_real.py [--data DIR] [--model MODEL.pt] [--json OUT]
"""
from __future__ import annotations

import argparse
import platform

import numpy as np
import torch

from htd_refine.cues.predict import init_joints_from_sequence, predict_cues
from htd_refine.data import data_dir, gvhmr_demo_outputs
from htd_refine.io.atomic import save_json
from htd_refine.io.readers import read_input

XI_V = 0.1  # m/s, contact speed threshold (optim defaults)
ANKLES = (15, 16)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(data_dir()))
    ap.add_argument("--model", default=None)
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    demos = gvhmr_demo_outputs(args.data)
    if not demos:
        raise SystemExit(f"no GVHMR outputs under {args.data}/hmr_outputs")
    print(f"machine: {platform.machine()}, torch {torch.__version__}, 1 thread; xi_v = {XI_V} m/s")
    print(f"{'demo':<12}{'frames':>7}{'cue-slow %':>12}{'init-slow %':>12}{'both %':>8}"
          f"{'cue ankle m/s':>15}{'init ankle m/s':>16}{'cue all m/s':>13}{'init all m/s':>14}")
    res = {}
    for path in demos:
        seq = read_input(path)
        cues = predict_cues(seq, model_path=args.model)
        init = init_joints_from_sequence(seq)
        v_init = np.linalg.norm(np.diff(init, axis=0), axis=-1) * seq.fps  # (T-1, 17) m/s, frames 1..T-1
        v_cue = np.linalg.norm(cues.vel[1:], axis=-1)
        a_cue, a_init = v_cue[:, ANKLES], v_init[:, ANKLES]
        cue_slow = (a_cue < XI_V).mean(0)
        init_slow = (a_init < XI_V).mean(0)
        both = ((a_cue < XI_V) & (a_init < XI_V)).mean(0)
        name = path.parent.name
        r = {"frames": seq.num_frames, "cue_slow_pct": float(100 * cue_slow.mean()),
             "init_slow_pct": float(100 * init_slow.mean()), "both_pct": float(100 * both.mean()),
             "cue_ankle_median_m_s": float(np.median(a_cue)), "init_ankle_median_m_s": float(np.median(a_init)),
             "cue_all_median_m_s": float(np.median(v_cue)), "init_all_median_m_s": float(np.median(v_init)),
             "model": cues.meta.get("model"), "init_stream": cues.meta.get("init_stream")}
        res[name] = r
        print(f"{name:<12}{r['frames']:>7}{r['cue_slow_pct']:>12.1f}{r['init_slow_pct']:>12.1f}{r['both_pct']:>8.1f}"
              f"{r['cue_ankle_median_m_s']:>15.3f}{r['init_ankle_median_m_s']:>16.3f}"
              f"{r['cue_all_median_m_s']:>13.3f}{r['init_all_median_m_s']:>14.3f}")
    if args.json:
        save_json(args.json, res)


if __name__ == "__main__":
    main()
