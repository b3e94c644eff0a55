"""A walking-like motion made by the body itself: the built-in example of ``htd-refine demo``.

No licensed data and no ``../shared`` needed. The gait is a sum of sinusoids on hip, knee,
ankle, shoulder and elbow flexion, with a pelvis bob and sway, while the root walks forward
and turns slowly. It is not meant to be biomechanically exact, only plausible and smooth
(its jitter is near zero), so that corruption and refinement are easy to see.
"""
from __future__ import annotations

import numpy as np

from ..conventions import DEFAULT_FPS, SMPL_JOINT_NAMES
from ..sequence import MotionSequence

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}


def walking_params(num_frames: int = 240, fps: float = DEFAULT_FPS, speed_mps: float = 1.2,
                   cadence_hz: float = 0.9, turn_rad_per_s: float = 0.15, pelvis_height_m: float = 0.93):
    """World-space SMPL-style parameters (family ``smpl``) of a walk: dict of (T,3), (T,69), (T,3) arrays.

    ``pelvis_height_m`` is the rest pelvis height above the ground (y = 0), metres.
    """
    t = np.arange(num_frames) / fps
    ph = 2 * np.pi * cadence_hz * t
    pose = np.zeros((num_frames, 24, 3))
    # Flexion is rotation about the joint's x axis (SMPL rest frame: x = subject's left).
    hip = 0.45 * np.sin(ph)
    pose[:, _J["left_hip"], 0] = -hip
    pose[:, _J["right_hip"], 0] = hip
    pose[:, _J["left_knee"], 0] = 0.6 * np.clip(np.sin(ph + 1.2), 0, None) + 0.05
    pose[:, _J["right_knee"], 0] = 0.6 * np.clip(np.sin(ph + 1.2 + np.pi), 0, None) + 0.05
    pose[:, _J["left_ankle"], 0] = 0.15 * np.sin(ph - 0.6)
    pose[:, _J["right_ankle"], 0] = -0.15 * np.sin(ph - 0.6)
    pose[:, _J["left_shoulder"], 2] = -1.2  # arms down from the T-pose
    pose[:, _J["right_shoulder"], 2] = 1.2
    pose[:, _J["left_shoulder"], 0] = 0.35 * np.sin(ph)
    pose[:, _J["right_shoulder"], 0] = -0.35 * np.sin(ph)
    pose[:, _J["left_elbow"], 1] = 0.3 + 0.15 * np.sin(ph)
    pose[:, _J["right_elbow"], 1] = -0.3 + 0.15 * np.sin(ph)
    pose[:, _J["spine1"], 1] = 0.08 * np.sin(ph)
    heading = turn_rad_per_s * t
    global_orient = np.zeros((num_frames, 3))
    global_orient[:, 1] = heading
    # Walk along the heading direction (the body faces +z at heading 0).
    dx = speed_mps / fps * np.sin(heading)
    dz = speed_mps / fps * np.cos(heading)
    root = np.stack([np.cumsum(dx), pelvis_height_m + 0.02 * np.cos(2 * ph), np.cumsum(dz)], -1)
    root[:, 0] += 0.02 * np.sin(ph)
    return dict(global_orient=global_orient, body_pose=pose[:, 1:].reshape(num_frames, 69), pelvis_world=root)


def orbit_camera(pelvis_world: np.ndarray, fps: float = DEFAULT_FPS, distance_m: float = 4.0,
                 height_m: float = 1.4, image_size=(1920, 1080), seed: int = 0):
    """A hand-held camera that walks along with the subject at ``distance_m``, looking at the pelvis.

    Returns ``R_w2c (T,3,3)``, ``t_w2c (T,3)`` (world-to-camera, OpenCV camera axes), ``K (T,3,3)``.
    """
    rng = np.random.default_rng(seed)
    T = len(pelvis_world)
    t = np.arange(T) / fps
    side = np.stack([np.sin(0.2 * t + 1.0), np.zeros(T), np.cos(0.2 * t + 1.0)], -1)
    shake = np.cumsum(rng.normal(0, 0.002, (T, 3)), 0)
    centre = pelvis_world * np.array([1, 0, 1]) + distance_m * side + np.array([0, height_m, 0]) + shake
    R = np.zeros((T, 3, 3))
    for i in range(T):
        z = pelvis_world[i] - centre[i]
        z /= np.linalg.norm(z)
        x = np.cross(np.array([0.0, -1.0, 0.0]), z)  # OpenCV: y down, so "up" is -y
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R[i] = np.stack([x, y, z])  # rows: camera axes in world coordinates
    t_w2c = -np.einsum("tij,tj->ti", R, centre)
    w, h = image_size
    f = float(np.hypot(w, h))
    K = np.tile(np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]]), (T, 1, 1))
    return R, t_w2c, K


def walking_sequence(num_frames: int = 240, fps: float = DEFAULT_FPS, body=None, seed: int = 0) -> MotionSequence:
    """The demo's clean ground truth: a walk seen by a moving camera, as a :class:`MotionSequence` (family smpl)."""
    import torch

    from ..body import SkeletonBody

    body = body or SkeletonBody("smpl")
    p = walking_params(num_frames, fps)
    J0 = body.rest_pelvis().detach().cpu().numpy().astype(np.float64)
    transl = p["pelvis_world"] - J0
    with torch.no_grad():
        out = body(torch.as_tensor(p["global_orient"], dtype=body.dtype), torch.as_tensor(p["body_pose"], dtype=body.dtype),
                   torch.as_tensor(transl, dtype=body.dtype))
    transl[:, 1] -= float(out.feet[..., 1].min())  # lowest foot point of the clip on the ground (y = 0)
    R, t, K = orbit_camera(transl + J0, fps, seed=seed)
    return MotionSequence(global_orient=p["global_orient"].astype(np.float32), body_pose=p["body_pose"].astype(np.float32),
                          transl=transl.astype(np.float32), R_w2c=R.astype(np.float32), t_w2c=t.astype(np.float32),
                          K=K.astype(np.float32), fps=fps, family="smpl", image_size=(1920, 1080),
                          meta={"source": "built-in walking example", "format": "synthetic"})
