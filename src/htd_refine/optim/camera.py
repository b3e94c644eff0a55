"""Smoothing a camera recovered in closed form (pre-processing before refinement).

GVHMR and WHAM save no camera; their users (and our readers) recover one exactly from the
world and in-camera root parameters (:func:`~htd_refine.optim.transforms.extrinsics_from_roots`).
That camera inherits the frame-to-frame noise of *both* network outputs: on the real GVHMR
demo 1 its centre has a jitter of 14.8 (10 m/s³), more than twice the body's own 6.4. A phone
camera moves smoothly, and E_V / E_A compare velocities in each frame's camera, so a jittery
camera makes the optimizer add that jitter to the world motion to match smooth camera-space
cues (measured: world jitter 6.4 → 7.0 with PVA-Net cues on the raw camera, 6.4 → 2.9 on the
smoothed one). We therefore low-pass such cameras: rotations as quaternions (hemisphere-
aligned, renormalised) and camera centres, with a Gaussian of ``sigma_frames``.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..sequence import MotionSequence

#: ``meta['camera']`` value of readers and simulators whose camera was recovered from roots.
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
