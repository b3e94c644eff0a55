"""Which frames the contact IK has work on (issue 22: could it solve only those and copy the rest?).

    PYTHONPATH=src python benchmarks/ik_frames.py                       # the long_refine.py walk, 1,000 frames
    PYTHONPATH=src python benchmarks/ik_frames.py --input ../shared/data/hmr_outputs/gvhmr_demo1/hmr4d_results.pt

Runs ``pipeline.refine_file`` with default options (one thread) and wraps the contact post-processing's IK
(``optim.postproc.contact_ik``): a frame is *active* where its contact residual is nonzero (a contact target
differs from the refined point by more than 1 µm, on a point the IK pins: ever stationary). Prints the active
frames and, for the frames farther than k frames from every active one, how far the IK moved their joints anyway
(through E_smooth's third differences): what solving only the active frames (plus k) and copying the rest would
change. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _report(act: np.ndarray, moved: np.ndarray) -> None:
    T = len(act)
    idx = np.nonzero(act)[0]
    dist = np.abs(np.arange(T)[:, None] - idx[None, :]).min(1) if len(idx) else np.full(T, T)
    print(f"  {T} frames, {int(act.sum())} active ({act.mean():.0%})")
    for k in (0, 5, 10, 20):
        far = dist > k
        top = f"{1e3 * moved[far].max():.4f} mm" if far.any() else "-"
        print(f"  farther than {k:2d} frames from an active one: {int(far.sum()):5d} frames, joints moved up to {top}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--input", nargs="*", help="HMR outputs (default: the 1,000-frame walk of long_refine.py)")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    import htd_refine.optim.postproc as postproc
    from htd_refine.pipeline import RefineJob, refine_file
    from htd_refine.pipeline.options import options_from_cli

    ik = postproc.contact_ik

    def wrapped(body, params, betas, targets, p, config=postproc.PostprocConfig(), X_ref=None, ftol=None):
        with torch.no_grad():
            o = body(params["global_orient"], params["body_pose"], params["transl"], betas)
            r = ((postproc.contact_points(o) - targets).norm(dim=-1) * (p > 0).any(0)).cpu().numpy()
        new, stats = ik(body, params, betas, targets, p, config, X_ref=X_ref, ftol=ftol)
        with torch.no_grad():
            o2 = body(new["global_orient"], new["body_pose"], new["transl"], betas)
            moved = (o2.joints - o.joints).norm(dim=-1).amax(-1).cpu().numpy()
        _report((r > 1e-6).any(1), moved)
        return new, stats

    postproc.contact_ik = wrapped
    with tempfile.TemporaryDirectory() as tmp:
        inputs = a.input
        if not inputs:
            from long_refine import write_inputs

            inputs = [str(write_inputs(1000, Path(tmp))[0])]
        for path in inputs:
            print(path)
            refine_file(RefineJob(input=path, output=None, options=options_from_cli({"threads": 1, "quiet": True})))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
