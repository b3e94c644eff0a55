"""Smoothing the input camera over time (pre-processing before refinement).

E_V and E_A compare velocities and accelerations in each frame's camera. A camera estimate
jitters from frame to frame (SLAM noise; and a camera recovered in closed form from GVHMR's or
WHAM's world and in-camera roots inherits the noise of both network outputs), while a real
phone or tripod camera moves smoothly. To match smooth camera-space cues through a jittery
camera, the optimizer has to copy the camera's jitter into the world motion. Measured:

* real GVHMR demo 1 (camera-centre jitter 14.8 against the body's 6.4, 10 m/s³): world jitter
  6.4 → 7.0 after refinement with PVA-Net cues on the raw camera, 6.4 → 2.9 on the smoothed one;
* simulated TRAM-like walks (synthetic, not benchmark clips; SLAM-like camera with 0.05° and
  2 mm per-frame noise): jitter after refinement 19–33 on the raw camera, 5–15 smoothed, MPJAE
  1.9–3.3 → 1.5–3.1, WA-MPJPE unchanged.

Rotations are low-passed as quaternions (one hemisphere, renormalised) and camera centres
directly, with a Gaussian of ``sigma_frames`` (default 3 frames = 0.1 s at 30 fps, short
enough to keep a deliberate pan). A static camera is unchanged.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..sequence import MotionSequence

#: ``meta['camera']`` value of readers and simulators whose camera was recovered from roots
#: (reported by ``inspect``).
FROM_ROOTS = "from roots"


def smooth_camera(seq: MotionSequence, sigma_frames: float = 3.0) -> MotionSequence:
    """The sequence with its world-to-camera extrinsics low-passed over time (σ in frames)."""
    if sigma_frames <= 0 or seq.num_frames < 3:
        return seq
    R = np.asarray(seq.R_w2c, np.float64)
    C = -np.einsum("tji,tj->ti", R, np.asarray(seq.t_w2c, np.float64))
    q = Rotation.from_matrix(R).as_quat()
    for i in range(1, len(q)):  # one hemisphere, so that averaging neighbours is meaningful
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    q = gaussian_filter1d(q, sigma_frames, axis=0, mode="nearest")
    Rs = Rotation.from_quat(q / np.linalg.norm(q, axis=-1, keepdims=True)).as_matrix()
    Cs = gaussian_filter1d(C, sigma_frames, axis=0, mode="nearest")
    ts = -np.einsum("tij,tj->ti", Rs, Cs)
    meta = {**seq.meta, "camera_smoothing_sigma_frames": float(sigma_frames)}
    return seq.replace(R_w2c=Rs.astype(seq.R_w2c.dtype), t_w2c=ts.astype(seq.t_w2c.dtype), meta=meta)
