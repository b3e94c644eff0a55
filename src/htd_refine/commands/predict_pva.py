"""``htd-refine predict-pva INPUT -o CUES.npz``: PVA-Net cues from 2D keypoints.

INPUT is either any HMR output ``refine`` reads that carries 2D keypoints (GVHMR's
``preprocess_vitpose.pt`` next to ``hmr4d_results.pt``, the project's npz with ``kp2d``), or
a keypoints npz: ``kp2d (T,17,2)`` px or ``(T,17,3)`` [x, y, conf], ``K (3,3)`` or
``(T,3,3)`` px, ``fps``; optional ``kp2d_conf (T,17)`` and ``bbx_xys (T,3)``.
The output is a cues npz (:func:`htd_refine.cues.cues.save_cues_npz`) for ``refine --cues``.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .refine import add_input_arguments


def add_arguments(p) -> None:
    add_input_arguments(p)
    p.add_argument("-o", "--out", required=True, metavar="CUES.npz", help="output cues npz")
    p.add_argument("--model", default=None, metavar="MODEL.pt", help="PVA-Net model (default: the shipped one)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    p.add_argument("--device", default="cpu")


def read_keypoints_npz(path: Path, fps_override=None) -> dict:
    """Read a keypoints npz (see module doc) → dict(kp2d, kp2d_conf, K, fps, bbx_xys); InputError on bad fields."""
    import numpy as np

    from ..core.errors import InputError
    from ..io.npz import npz_get
    from ..io.validate import as_array, check_fps, check_intrinsics, check_min_frames

    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # truncated or not an npz
        raise InputError(f"{path}: not a readable npz ({e.__class__.__name__})") from None
    with z:
        files = set(z.files)
        kp = as_array(npz_get(z, path, "kp2d"), path, "kp2d").astype(np.float32)
        if kp.ndim != 3 or kp.shape[1] != 17 or kp.shape[2] not in (2, 3):
            raise InputError(f"{path}: field 'kp2d' has shape {tuple(kp.shape)}, expected (T,17,2) or (T,17,3)")
        T = kp.shape[0]
        check_min_frames(T, path, "kp2d")
        conf = kp[..., 2] if kp.shape[2] == 3 else (
            as_array(npz_get(z, path, "kp2d_conf"), path, "kp2d_conf") if "kp2d_conf" in files else None)
        if "K" not in files:
            raise InputError(f"{path}: field 'K' (intrinsics, (3,3) or (T,3,3) px) is missing")
        K = check_intrinsics(as_array(npz_get(z, path, "K"), path, "K"), path, "K")
        if fps_override is not None:
            fps = check_fps(fps_override, path, "--fps")
        elif "fps" in files:
            fps = check_fps(as_array(npz_get(z, path, "fps"), path, "fps"), path, "fps")
        else:
            raise InputError(f"{path}: field 'fps' is missing (or pass --fps)")
        bbx = as_array(npz_get(z, path, "bbx_xys"), path, "bbx_xys") if "bbx_xys" in files else None
    if conf is not None:
        conf = np.clip(np.asarray(conf, np.float32), 0.0, 1.0)
        if conf.shape != (T, 17):
            raise InputError(f"{path}: field 'kp2d_conf' has shape {tuple(conf.shape)}, expected ({T},17)")
    if bbx is not None and bbx.shape != (T, 3):
        raise InputError(f"{path}: field 'bbx_xys' has shape {tuple(bbx.shape)}, expected ({T},3)")
    return {"kp2d": kp[..., :2], "kp2d_conf": conf, "K": K, "fps": fps, "bbx_xys": bbx}


def _is_keypoints_npz(path: Path) -> bool:
    import numpy as np

    if path.suffix.lower() != ".npz" or not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
    except Exception:
        return False
    return "kp2d" in keys and "global_orient" not in keys


def run(args) -> int:
    import torch

    from ..core.device import check_device
    from ..core.errors import InputError
    from ..cues.cues import save_cues_npz
    from ..cues.predict import predict_cues, predict_from_keypoints
    from ..io.atomic import check_outputs
    from .refine import read_any

    torch.set_num_threads(max(1, args.threads))
    path = Path(args.input)
    # Before any work: the output must be writable and not one of the inputs; model and device must load.
    check_outputs(args, [("-o", args.out)])
    check_device(args.device)
    if args.model:
        from ..cues.pva.checkpoint import check_model_file  # builds the network it describes (meta device first)

        check_model_file(args.model, "--model")
    if _is_keypoints_npz(path):
        d = read_keypoints_npz(path, args.fps)
        cues = predict_from_keypoints(d["kp2d"], d["kp2d_conf"], d["K"], d["fps"], model_path=args.model,
                                      device=args.device, bbx_xys=d["bbx_xys"], source=str(path))
    else:
        seq = read_any(args)
        if seq.kp2d is None:
            raise InputError(f"{path}: the input has no 2D keypoints (field 'kp2d'); PVA-Net needs COCO-17 "
                             "detections (GVHMR: preprocess_vitpose.pt beside hmr4d_results.pt; or a keypoints "
                             "npz with kp2d (T,17,2|3), K, fps)")
        cues = predict_cues(seq, model_path=args.model, device=args.device)
    save_cues_npz(args.out, cues)
    print(f"predict-pva: wrote {args.out} ({cues.num_frames} frames at {cues.fps:g} fps; kp2d px, vel m/s, "
          f"acc m/s^2 in the camera frame)", file=sys.stderr)
    return 0
