"""GVHMR ``hmr4d_results.pt`` reader.

What GVHMR's demo writes (``torch.save`` of a dict of tensors, read with ``weights_only=True``):

* ``smpl_params_global``: ``body_pose (T,63)``, ``betas (T,10)``, ``global_orient (T,3)``,
  ``transl (T,3)``: **SMPL-X** parameters in GVHMR's gravity-aligned, **y-up** world
  (metres). ``transl`` is SMPL-X's translation parameter (model origin), not the pelvis.
* ``smpl_params_incam``: the same parameters in the camera frame (OpenCV, y down).
* ``K_fullimg (T,3,3)``: intrinsics of the full image (pixels).
* ``net_outputs``: raw network outputs (ignored).

GVHMR saves **no camera extrinsics**. Both parameter sets share the body pose, so the
world-to-camera map follows in closed form from the two root parameterisations:
``R_w2c = R_c R_wᵀ`` and ``t_w2c = (I − R_w2c) J0 + transl_c − R_w2c transl_w`` with
``J0 = body.rest_pelvis()``; with these, the world-parameter body mapped into the camera
coincides with the in-camera body exactly (same body, same ``J0``).

Beside the results the demo writes ViTPose keypoints ``preprocess_vitpose.pt`` (or
``preprocess/vitpose.pt``): ``(T,17,3)`` COCO-17 ``[x, y, conf]`` in full-image pixels, and
boxes ``preprocess_bbx.pt`` (or ``preprocess/bbx.pt``): ``bbx_xyxy (T,4)``, ``bbx_xys (T,3)``;
both are found automatically. GVHMR works at 30 fps. The image size comes from the input
video's MP4 header when one is beside the results, else it is estimated as twice the
principal point (noted in ``meta['notes']``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...conventions import CAMERA_FROM_ROOTS as FROM_ROOTS
from ...core.errors import InputError
from ...core.geometry import extrinsics_from_roots
from ..probe import image_size_near, load_torch
from ..tracks import make_sequence, static_camera
from ..units import centimetre_scale
from ..validate import as_array, check_intrinsics, check_lengths, check_min_frames, warn_note

FPS = 30.0
FAMILY = "smplx"
PARAM_KEYS = ("body_pose", "betas", "global_orient", "transl")


def find_sidecar(folder: Path, names: tuple[str, ...]) -> Optional[Path]:
    for n in names:
        p = folder / n
        if p.exists():
            return p
    return None


def _params(path, data, key: str, T: Optional[int] = None) -> dict:
    d = data.get(key)
    if not isinstance(d, dict):
        raise InputError(f"{path}: missing field {key!r} (a dict of SMPL-X parameters)")
    out = {
        "global_orient": as_array(d.get("global_orient"), path, f"{key}.global_orient", (None, 3)),
        "body_pose": as_array(d.get("body_pose"), path, f"{key}.body_pose", (None, 63)),
        "transl": as_array(d.get("transl"), path, f"{key}.transl", (None, 3)),
    }
    if d.get("betas") is not None:
        b = as_array(d["betas"], path, f"{key}.betas")
        out["betas"] = b if b.ndim == 2 else np.broadcast_to(b.reshape(1, -1), (out["transl"].shape[0], b.size))
    n = check_lengths(path, **{f"{key}.{k}": v for k, v in out.items()})
    check_min_frames(n, path, f"{key}.transl")
    if T is not None and n != T:
        raise InputError(f"{path}: {key!r} has {n} frames, 'smpl_params_global' has {T}")
    return out


def _sidecars(folder: Path, path: Path, T: int, meta: dict):
    """ViTPose keypoints (T,17,2) px and confidences (T,17) beside a GVHMR result (or None, None); boxes go
    into ``meta`` (``bbx_xyxy``, ``bbx_xys``), as does the keypoint file's name."""
    kp2d = conf = None
    vp = find_sidecar(folder, ("preprocess_vitpose.pt", "preprocess/vitpose.pt"))
    if vp is not None:
        kp = as_array(load_torch(vp, "ViTPose keypoint file"), vp, "keypoints", (None, 17, 3))
        if kp.shape[0] != T:
            raise InputError(f"{vp}: keypoints have {kp.shape[0]} frames, {path} has {T}")
        kp2d, conf = kp[..., :2], np.clip(kp[..., 2], 0.0, 1.0)
        meta["kp2d_source"] = str(vp)
    bx = find_sidecar(folder, ("preprocess_bbx.pt", "preprocess/bbx.pt"))
    if bx is not None:
        b = load_torch(bx, "bounding-box file")
        if isinstance(b, dict) and "bbx_xyxy" in b:
            meta["bbx_xyxy"] = as_array(b["bbx_xyxy"], bx, "bbx_xyxy", (T, 4)).astype(np.float32)
            if "bbx_xys" in b:
                meta["bbx_xys"] = as_array(b["bbx_xys"], bx, "bbx_xys", (T, 3)).astype(np.float32)
    return kp2d, conf


def read_gvhmr(path, *, body=None, fps: float = FPS, image_size=None) -> "MotionSequence":  # noqa: F821
    """Read GVHMR output (``hmr4d_results.pt`` or the folder holding it) as a MotionSequence.

    body: the body whose rest pelvis ``J0`` recovers the extrinsics (default
        ``SkeletonBody('smplx')``); use the same body downstream.
    fps: frame rate (GVHMR: 30).
    image_size: (width, height) override.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "hmr4d_results.pt"
    notes: list[str] = []
    data = load_torch(path, "GVHMR result file")
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a dict with 'smpl_params_global', got {type(data).__name__}")
    g = _params(path, data, "smpl_params_global")
    T = g["transl"].shape[0]
    c = _params(path, data, "smpl_params_incam", T) if "smpl_params_incam" in data else None
    s = centimetre_scale(path, notes, g["transl"], None if c is None else c["transl"], fps)
    g["transl"] = g["transl"] * s
    if c is not None:
        c["transl"] = c["transl"] * s
    betas = g.get("betas")
    betas = None if betas is None else betas.mean(0)
    folder = path.parent

    # Intrinsics and image size.
    K = as_array(data["K_fullimg"], path, "K_fullimg") if "K_fullimg" in data else None
    if K is not None:
        if K.shape == (3, 3):
            K = np.broadcast_to(K, (T, 3, 3))
        if K.shape != (T, 3, 3):
            raise InputError(f"{path}: field 'K_fullimg' has shape {tuple(K.shape)}, expected ({T},3,3)")
        check_intrinsics(K, path, "K_fullimg")
    if image_size is None:
        found = image_size_near(folder)
        if found:
            image_size, video = found
            notes.append(f"image size {image_size[0]}x{image_size[1]} from {Path(video).name}")
        elif K is not None:
            image_size = (int(round(2 * K[0, 0, 2])), int(round(2 * K[0, 1, 2])))
            notes.append(f"image size {image_size[0]}x{image_size[1]} estimated as twice the principal point")

    # Extrinsics (closed form), else a static camera.
    body = default_body(FAMILY, body)
    J0 = rest_pelvis(body, betas)
    incam = None
    if c is not None:
        R, t = extrinsics_from_roots(g["global_orient"], g["transl"], c["global_orient"], c["transl"], J0)
        incam = {"global_orient": c["global_orient"], "transl": c["transl"]}
        if np.abs(c["body_pose"] - g["body_pose"]).max() > 1e-3:
            warn_note(notes, f"{path}: 'smpl_params_incam.body_pose' differs from the global one; "
                             "extrinsics use the root parameters only")
        notes.append("extrinsics recovered in closed form from global vs in-camera root parameters "
                     f"(J0 = rest pelvis of {type(body).__name__}({body.family}))")
    else:
        R, t, K0 = static_camera(path, T, notes, image_size)
        K = K0 if K is None else K
    if K is None:
        from ..npz import default_camera

        K = default_camera(T, image_size or (1920, 1080))[2]
        warn_note(notes, f"{path}: no 'K_fullimg'; using a default focal length (image diagonal)")

    meta = {"format": "gvhmr", "camera": FROM_ROOTS if c is not None else "static", "track": 0,
            "tracks": {0: {"frames": T, "first": 0, "last": T - 1}}, "frames": np.arange(T),
            "world": "gravity-aligned, y up (GVHMR)"}
    kp2d, conf = _sidecars(folder, path, T, meta)  # 2D keypoints and boxes beside the results
    return make_sequence(
        path, go_w=g["global_orient"], body_pose=g["body_pose"], transl_w=g["transl"], R_w2c=R, t_w2c=t, K=K,
        fps=fps, family=FAMILY, betas=betas, image_size=image_size, kp2d=kp2d, kp2d_conf=conf, incam=incam,
        meta=meta, notes=notes,
    )
