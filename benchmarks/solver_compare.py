"""Side-by-side tables of HTD-Refine with Adam (``htd_refine``) and with LM (``htd_refine_lm``) from bench JSONs.

    htd-refine bench --mocap ../shared/data/mocap --max-clips 6 --train-clips 6 --max-frames 240 \\
        --methods init,htd_refine,htd_refine_lm --init tram,gvhmr --camera-source roots --seed 0 --json s0.json
    (the same with --seed 1 --json s1.json)
    python benchmarks/solver_compare.py s0.json s1.json

Per init and scene: each metric for init / Adam / LM, averaged over the given seeds, and the
seed noise, taken as the largest |seed 0 − seed 1| difference of the Adam method (and of LM) on
that metric. A metric counts as "worse" for LM when LM − Adam exceeds that noise.
"""
from __future__ import annotations

import json
import sys

KEYS = ("jitter", "fs", "mpjve", "mpjae", "wa_mpjpe", "w_mpjpe", "rte", "pa_mpjpe")
TITLES = {"jitter": "Jitter", "fs": "FS", "mpjve": "MPJVE", "mpjae": "MPJAE", "wa_mpjpe": "WA-MPJPE",
          "w_mpjpe": "W-MPJPE", "rte": "RTE", "pa_mpjpe": "PA-MPJPE"}


def main(paths) -> int:
    runs = [json.load(open(p)) for p in paths]
    inits = [k for k in runs[0] if not k.startswith("_")]
    worse = []
    for init in inits:
        for scene in runs[0][init]:
            rows = {}
            for m in ("init", "htd_refine", "htd_refine_lm"):
                vals = [r[init][scene].get(m) for r in runs if m in r.get(init, {}).get(scene, {})]
                if vals:
                    rows[m] = vals
            if "htd_refine_lm" not in rows or "htd_refine" not in rows:
                continue
            print(f"\n#### {init}, {scene} ({len(rows['htd_refine'])} seed(s))\n")
            print("| method | " + " | ".join(TITLES[k] for k in KEYS) + " |")
            print("|---|" + "---|" * len(KEYS))
            mean = {m: {k: sum(v[k] for v in vals) / len(vals) for k in KEYS} for m, vals in rows.items()}
            noise = {k: max((abs(rows[m][0][k] - rows[m][1][k]) for m in ("htd_refine", "htd_refine_lm")
                             if len(rows[m]) > 1), default=0.0) for k in KEYS}
            for m, label in (("init", "init"), ("htd_refine", "HTD-Refine, Adam-1500"), ("htd_refine_lm", "HTD-Refine, "
                                                                                                          "LM")):
                if m in mean:
                    print(f"| {label} | " + " | ".join(f"{mean[m][k]:.2f}" for k in KEYS) + " |")
            if len(rows["htd_refine"]) > 1:
                print("| seed noise (max \\|s0 − s1\\|) | " + " | ".join(f"{noise[k]:.2f}" for k in KEYS) + " |")
            for k in KEYS:
                d = mean["htd_refine_lm"][k] - mean["htd_refine"][k]
                if d > noise[k] + 1e-9:
                    worse.append(f"{init}/{scene} {TITLES[k]}: LM {mean['htd_refine_lm'][k]:.2f} vs Adam "
                                 f"{mean['htd_refine'][k]:.2f} (noise {noise[k]:.2f})")
    print("\nLM worse than Adam beyond the seed noise:" + ("" if worse else " none"))
    for w in worse:
        print("  " + w)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
