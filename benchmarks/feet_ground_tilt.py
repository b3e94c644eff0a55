"""The tilt of the contact term's ground on the dev pool (issue 21, round 5): which ``ground_tilt_deg`` limit a
seed's fits would hit, without solving anything.

For each dev-pool case (``feet_contacts_diag.dev_cases``: clip, scene/source, init) the soft contact term is built
on the init as the refinement builds it (:func:`htd_refine.optim.energy_contact.make_contact_term`, ``on()``, the
post-processing's "auto" ground, tilt limit off), and its fitted plane's tilt (degrees) and height are printed,
and the fit's rms (mm, its inliers), with the GT floor's own tilt (a fit to the GT's feet) beside it; then the count
of fits above 2, 3, 5 and 7 degrees.

    python benchmarks/feet_ground_tilt.py [--clips 0,1,2,3,4,5] [--keys static/roots,...] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from feet_contacts_diag import dev_case_arguments, dev_cases  # noqa: E402

from htd_refine.bench.feet import gt_ground  # noqa: E402
from htd_refine.optim.body64 import as_float64_body  # noqa: E402
from htd_refine.optim.energy_contact import ContactEnergyConfig, make_contact_term  # noqa: E402

KEYS = "static/roots,static/exact,static/slam,moving/roots,moving/exact,moving/slam"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    dev_case_arguments(ap, KEYS)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = replace(ContactEnergyConfig.on(), ground_tilt_deg=90.0)
    tilts = []
    print("clip init key | term tilt deg, height m, rms mm | GT floor tilt deg")
    for ci, init, key, gt, _, seq, cues, body in dev_cases(a):
        d = seq.torch(dtype=torch.float64)
        b64 = as_float64_body(body)
        params = {k: d[k] for k in ("body_pose", "global_orient", "transl")}
        vel = None if cues.vel is None else torch.as_tensor(cues.vel, dtype=torch.float64)
        term = make_contact_term(b64, params, None, seq.fps, d["R_w2c"], d["t_w2c"], vel, cfg, "auto")
        g = gt_ground(gt)
        if term is None or term.normal is None:
            print(f"{ci} {init:5s} {key:13s} | no ground | {g.tilt_deg():.2f}")
            continue
        tilt = float(np.degrees(np.arccos(np.clip(float(term.normal[1]), -1.0, 1.0))))
        tilts.append(tilt)
        rms = (term.info or {}).get("rms_m")
        rms = float("nan") if rms is None else 1000.0 * rms
        print(f"{ci} {init:5s} {key:13s} | {tilt:6.2f} {term.height:7.3f} {rms:6.1f} | {g.tilt_deg():.2f}", flush=True)
    t = np.asarray(tilts)
    print(f"{len(t)} fits; max {t.max():.2f} deg; above 2/3/5/7 deg: "
          + " / ".join(str(int((t > x).sum())) for x in (2, 3, 5, 7)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
