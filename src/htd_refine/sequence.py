"""`MotionSequence`: the object that travels between readers, the optimizer, metrics and writers.

One person, T frames, world-space SMPL-style parameters (conventions in
:mod:`htd_refine.conventions`: world y-up, camera OpenCV, metres, seconds), the camera that
saw them and, where the source has them, 2D keypoints. Arrays are NumPy (float32/float64)
so that readers and writers need no torch; :meth:`MotionSequence.torch` converts.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from .conventions import DEFAULT_FPS, check_family


@dataclass
class MotionSequence:
    """World-space motion of one person and its camera.

    global_orient: (T,3) axis-angle of the pelvis in the world frame, radians.
    body_pose: (T,63) SMPL-X/SMPL-H body joints or (T,69) SMPL joints 1..23, axis-angle.
    transl: (T,3) world translation of the model origin, metres (SMPL convention, not the pelvis).
    betas: (S,) shape coefficients of ``family``'s model, or None.
    family: "smpl", "smplh" or "smplx": whose parameter conventions these are.
    fps: frames per second.
    R_w2c, t_w2c: (T,3,3), (T,3) world-to-camera extrinsics (metres).
    K: (T,3,3) intrinsics, pixels.
    image_size: (width, height) pixels, or None.
    kp2d, kp2d_conf: (T,17,2) COCO-17 pixels and (T,17) confidences in [0,1], or None.
    meta: free-form provenance (source file, format, track id, notes for ``inspect``).
    """

    global_orient: np.ndarray
    body_pose: np.ndarray
    transl: np.ndarray
    R_w2c: np.ndarray
    t_w2c: np.ndarray
    K: np.ndarray
    fps: float = DEFAULT_FPS
    family: str = "smpl"
    betas: Optional[np.ndarray] = None
    image_size: Optional[tuple[int, int]] = None
    kp2d: Optional[np.ndarray] = None
    kp2d_conf: Optional[np.ndarray] = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.family = check_family(self.family)
        T = self.num_frames
        if self.K.ndim == 2:
            self.K = np.broadcast_to(self.K, (T, 3, 3)).copy()
        expect = {
            "global_orient": (T, 3), "transl": (T, 3), "R_w2c": (T, 3, 3), "t_w2c": (T, 3), "K": (T, 3, 3),
        }
        for name, shape in expect.items():
            arr = getattr(self, name)
            if arr.shape != shape:
                raise ValueError(
                    f"{self.meta.get('source', 'sequence')}: field {name!r} has shape {arr.shape}, expected {shape}"
                )
        if self.body_pose.ndim != 2 or self.body_pose.shape[0] != T or self.body_pose.shape[1] not in (63, 69):
            raise ValueError(
                f"{self.meta.get('source', 'sequence')}: field 'body_pose' has shape {self.body_pose.shape}, "
                f"expected ({T},63) or ({T},69)"
            )
        if self.kp2d is not None:
            if self.kp2d.shape != (T, 17, 2):
                raise ValueError(
                    f"{self.meta.get('source', 'sequence')}: field 'kp2d' has shape {self.kp2d.shape}, "
                    f"expected ({T},17,2)"
                )
            if self.kp2d_conf is None:
                self.kp2d_conf = np.ones((T, 17), np.float32)

    @property
    def num_frames(self) -> int:
        return int(self.global_orient.shape[0])

    def replace(self, **changes) -> "MotionSequence":
        return replace(self, **changes)

    def torch(self, device=None, dtype=None) -> dict:
        """The array fields as torch tensors (float32 by default) on ``device``."""
        import torch

        dtype = dtype or torch.float32
        out = {}
        for name in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "betas", "kp2d", "kp2d_conf"):
            v = getattr(self, name)
            out[name] = None if v is None else torch.as_tensor(np.asarray(v), dtype=dtype, device=device)
        return out
