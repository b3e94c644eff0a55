"""Package a trained PVA-Net model file for shipping: fp16 parameters, the keypoint-head switch.

    python scripts/package_pva.py runs/x/pva_keypoint.pt src/htd_refine/cues/weights/pva_keypoint.pt \
        [--no-kp-head] [--keep-fp32]

Floating-point tensors of the state dict are stored in fp16 (half the file; `load_model`
casts them back to fp32 on load), integer buffers and the target statistics stay as they are.
``--no-kp-head`` sets ``extra["use_kp_head"] = False``: `predict_cues` then passes the input
detections through as keypoints (for a model whose keypoint head did not beat its input).
The output is written atomically; the input is never overwritten.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from htd_refine.cues.pva.checkpoint import load_checkpoint
from htd_refine.io.atomic import atomic_path


def package(src: Path, dst: Path, kp_head: bool = True, fp16: bool = True) -> Path:
    if src.resolve() == dst.resolve():
        raise ValueError(f"{dst}: the output must not be the input")
    ckpt = load_checkpoint(src)
    if fp16:
        ckpt["state_dict"] = {k: (v.half() if v.is_floating_point() else v) for k, v in ckpt["state_dict"].items()}
    extra = dict(ckpt.get("extra") or {})
    extra["use_kp_head"] = bool(kp_head)
    extra["packaged_from"] = src.name
    ckpt["extra"] = extra
    dst.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dst, suffix=".pt") as tmp:
        with open(tmp, "wb") as f:
            torch.save(ckpt, f)
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--no-kp-head", action="store_true", help="pass the input detections through as keypoints")
    ap.add_argument("--keep-fp32", action="store_true", help="do not halve the parameters")
    a = ap.parse_args(argv)
    try:
        out = package(a.src, a.dst, kp_head=not a.no_kp_head, fp16=not a.keep_fp32)
    except (OSError, ValueError) as e:
        print(f"package_pva: {e}", file=sys.stderr)
        return 2
    print(f"package_pva: wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
