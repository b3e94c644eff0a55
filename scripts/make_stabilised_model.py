"""Make the "stabilisation alone" variant of a PVA-Net model (issue 27, docs/pva.md): the same weights,
``dyn_frame="stabilised"`` and a camera stream whose MLP is zero, so the network's output is read as
stabilised dynamics and the camera's own share is added back at inference. No training.

    PYTHONPATH=src python scripts/make_stabilised_model.py \
        src/htd_refine/cues/weights/pva_keypoint.pt runs/i27/pva_stab0.pt
"""

from __future__ import annotations

import argparse
import dataclasses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    args = ap.parse_args(argv)
    from htd_refine.cues.features import CAM_FEAT_DIM
    from htd_refine.cues.pva import PVANet, load_model, save_model
    from htd_refine.cues.train import init_from_parent

    parent, _ = load_model(args.src)
    model = PVANet(dataclasses.replace(parent.config, cam_feat_dim=CAM_FEAT_DIM, dyn_frame="stabilised"))
    extra = dict(init_from_parent(model, args.src))
    extra["note"] = (
        f"{args.src} with dyn_frame='stabilised' and a zero camera stream (scripts/make_stabilised_model.py)"
    )
    save_model(args.dst, model.eval(), extra=extra)
    print(f"wrote {args.dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
