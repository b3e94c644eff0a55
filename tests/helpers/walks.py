"""Synthetic walks seen by a moving camera (the open SkeletonBody), and their exact cues: shared by the optim tests
and by benchmarks/ (refine_speed, long_refine, jerk_points)."""
import math

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import cues_from_joints_cam
from htd_refine.sequence import MotionSequence


def look_at(C, target):
    """World-to-camera (OpenCV) rotation for a camera at C (3,) looking at target (3,), world y up."""
    z = target - C
    z = z / np.linalg.norm(z)
    y = np.array([0.0, -1.0, 0.0])
    x = np.cross(y, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack((x, y, z))


def make_walk(T=120, fps=30.0, seed=0, pose_noise=0.0, root_noise=0.0, orient_noise=0.0, family="smpl"):
    """Walking-like motion: periodic legs and arms, forward root motion, a tracking camera.

    Returns a MotionSequence (float32); noise (rad, m) is white per frame, as HMR jitter.
    """
    t = np.arange(T) / fps
    ph = 2 * math.pi * 0.9 * t  # 0.9 Hz gait cycle
    pose = np.zeros((T, 23, 3))
    pose[:, 0, 0] = 0.45 * np.sin(ph)  # left hip flexion
    pose[:, 1, 0] = -0.45 * np.sin(ph)  # right hip
    pose[:, 3, 0] = 0.4 * (1 + np.sin(ph + 1.2))  # left knee
    pose[:, 4, 0] = 0.4 * (1 - np.sin(ph + 1.2))  # right knee
    pose[:, 15, 0] = -0.35 * np.sin(ph)  # left shoulder swing
    pose[:, 16, 0] = 0.35 * np.sin(ph)
    pose[:, 15, 2] = -1.2  # arms down
    pose[:, 16, 2] = 1.2
    pose[:, 17, 1] = -0.3 - 0.2 * np.sin(ph)  # elbows
    pose[:, 18, 1] = 0.3 - 0.2 * np.sin(ph)
    pose[:, 2, 1] = 0.1 * np.sin(ph)  # spine twist
    go = np.zeros((T, 3))
    go[:, 1] = 0.25 * np.sin(2 * math.pi * 0.15 * t)  # slow heading change
    transl = np.stack((0.3 * np.sin(2 * math.pi * 0.1 * t), 0.03 * np.cos(2 * ph) + 0.05, 1.1 * t), -1)
    rng = np.random.default_rng(seed)
    pose = pose + pose_noise * rng.normal(size=pose.shape)
    go = go + orient_noise * rng.normal(size=go.shape)
    transl = transl + root_noise * rng.normal(size=transl.shape)
    # Camera moves alongside, 4 m to the side, with a slow bob, looking at the person.
    C = np.stack(
        (4.0 + 0.3 * np.sin(2 * math.pi * 0.2 * t), 1.4 + 0.1 * np.sin(2 * math.pi * 0.3 * t), 0.8 * 1.1 * t - 0.5), -1
    )
    target = np.stack((0.3 * np.sin(2 * math.pi * 0.1 * t), np.full(T, 0.9), 1.1 * t), -1)
    R = np.stack([look_at(C[i], target[i]) for i in range(T)])
    tc = -np.einsum("tij,tj->ti", R, C)
    K = np.array([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]])
    f32 = lambda x: np.asarray(x, np.float32)  # noqa: E731
    return MotionSequence(global_orient=f32(go), body_pose=f32(pose.reshape(T, 69)), transl=f32(transl),
                          R_w2c=f32(R), t_w2c=f32(tc), K=f32(np.tile(K, (T, 1, 1))), fps=fps, family=family,
                          image_size=(1920, 1080))


def world_coco(body, seq):
    d = seq.torch()
    with torch.no_grad():
        return body(d["global_orient"], d["body_pose"], d["transl"]).coco17.double().numpy()


def exact_cues(body, seq):
    d = seq.torch()
    Jc = world_to_camera(torch.as_tensor(world_coco(body, seq)), d["R_w2c"].double(), d["t_w2c"].double())
    return cues_from_joints_cam(Jc.numpy(), seq.K, seq.fps)


def per_joint_error(J, J_ref):
    return np.linalg.norm(J - J_ref, axis=-1).mean()


def _look_at(C, target):
    z = target - C
    z = z / np.linalg.norm(z)
    x = np.cross(np.array([0.0, -1.0, 0.0]), z)
    x /= np.linalg.norm(x)
    return np.stack((x, np.cross(z, x), z))


def shaky_walk(T=120, fps=30.0, seed=0, noise=0.0, shake_deg=0.4, shake_m=0.004, meta=None):
    """A walk filmed by a hand-held camera with real shake (smooth over ~2 frames); ``noise`` adds HMR-like jitter."""
    t = np.arange(T) / fps
    ph = 2 * math.pi * 0.9 * t
    pose = np.zeros((T, 23, 3))
    pose[:, 0, 0], pose[:, 1, 0] = 0.45 * np.sin(ph), -0.45 * np.sin(ph)
    pose[:, 3, 0], pose[:, 4, 0] = 0.4 * (1 + np.sin(ph + 1.2)), 0.4 * (1 - np.sin(ph + 1.2))
    pose[:, 15, 2], pose[:, 16, 2] = -1.2, 1.2
    go = np.zeros((T, 3))
    go[:, 1] = 0.25 * np.sin(2 * math.pi * 0.15 * t)
    transl = np.stack((0.3 * np.sin(2 * math.pi * 0.1 * t), 0.03 * np.cos(2 * ph) + 0.05, 1.1 * t), -1)
    rng = np.random.default_rng(seed)
    shake = np.random.default_rng(100 + seed)  # the camera (and its shake) do not depend on the init noise
    C = np.stack((3.5 + 0.3 * np.sin(2 * math.pi * 0.2 * t), np.full(T, 1.4), 0.9 * 1.1 * t - 0.5), -1)
    sm = lambda n: gaussian_filter1d(n, 2.0, axis=0) / gaussian_filter1d(n, 2.0, axis=0).std()  # noqa: E731
    C = C + shake_m * sm(shake.normal(size=(T, 3)))
    target = np.stack((transl[:, 0], np.full(T, 0.9), transl[:, 2]), -1)
    R = np.stack([_look_at(C[i], target[i]) for i in range(T)])
    R = Rotation.from_rotvec(np.deg2rad(shake_deg) * sm(shake.normal(size=(T, 3)))).as_matrix() @ R
    tc = -np.einsum("tij,tj->ti", R, C)
    pose = pose + noise * rng.normal(size=pose.shape)
    go = go + noise * 0.5 * rng.normal(size=go.shape)
    transl = transl + noise * 0.4 * rng.normal(size=transl.shape)
    K = np.array([[1400.0, 0, 960], [0, 1400.0, 540], [0, 0, 1]])
    f32 = lambda x: np.asarray(x, np.float32)  # noqa: E731
    return MotionSequence(global_orient=f32(go), body_pose=f32(pose.reshape(T, 69)), transl=f32(transl), R_w2c=f32(R),
                          t_w2c=f32(tc), K=f32(np.tile(K, (T, 1, 1))), fps=fps, family="smpl", image_size=(1920, 1080),
                          meta=dict(meta or {}))


def coco(body, seq):
    d = seq.torch()
    with torch.no_grad():
        return body(d["global_orient"], d["body_pose"], d["transl"]).coco17.double().numpy()
