"""The camera policy: ``camera_smoothing="auto"`` smooths only cameras recovered from roots."""
import math

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import cues_from_joints_cam
from htd_refine.optim import CameraConfig, RefineConfig, SolverConfig, refine
from htd_refine.optim.camera import (FROM_ROOTS, GIVEN, STATIC, apply_camera_policy, camera_smoothing_sigma,
                                     camera_source, parse_camera_smoothing)
from htd_refine.sequence import MotionSequence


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


@pytest.fixture(scope="module")
def scene():
    body = SkeletonBody("smpl")
    clean = shaky_walk()
    d = clean.torch()
    Jc = world_to_camera(torch.as_tensor(coco(body, clean)), d["R_w2c"].double(), d["t_w2c"].double())
    return body, clean, cues_from_joints_cam(Jc.numpy(), clean.K, clean.fps)


def test_parse_and_sigma_rules():
    seq = shaky_walk(T=8)
    assert parse_camera_smoothing("auto") == "auto" and parse_camera_smoothing("2.5") == 2.5
    for bad in ("-1", "x", float("nan")):
        with pytest.raises(ValueError):
            parse_camera_smoothing(bad)
    assert camera_source(seq) == GIVEN  # unknown origin counts as given: never altered by auto
    assert camera_smoothing_sigma("auto", seq) == 0.0
    assert camera_smoothing_sigma("auto", seq.replace(meta={"camera": FROM_ROOTS})) == 3.0
    assert camera_smoothing_sigma("auto", seq.replace(meta={"camera": STATIC})) == 0.0
    assert camera_smoothing_sigma(1.5, seq) == 1.5 and camera_smoothing_sigma(0, seq.replace(meta={"camera": FROM_ROOTS})) == 0.0


def test_given_camera_is_bit_identical_under_auto(scene):
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.02, meta={"camera": GIVEN})
    out, info = apply_camera_policy(noisy, "auto")
    assert out is noisy and info["camera_smoothing_sigma_frames"] == 0.0 and info["camera_source"] == GIVEN
    res = refine(noisy, body, cues.replace(vel=None, acc=None), RefineConfig(solver=SolverConfig(iters=5),
                                                                             progress=False))
    assert np.array_equal(res.sequence.R_w2c, noisy.R_w2c) and np.array_equal(res.sequence.t_w2c, noisy.t_w2c)
    assert res.camera == {"camera_source": GIVEN, "camera_smoothing": "auto", "camera_smoothing_sigma_frames": 0.0,
                          "camera_refine": "auto", "camera_refined": False}
    assert res.report()["camera"]["camera_source"] == GIVEN


def test_recovered_camera_is_smoothed_under_auto(scene):
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.02, meta={"camera": FROM_ROOTS})
    res = refine(noisy, body, cues.replace(vel=None, acc=None), RefineConfig(solver=SolverConfig(iters=5),
                                                                             progress=False))
    assert res.camera["camera_smoothing_sigma_frames"] == 3.0 and res.camera["camera_source"] == FROM_ROOTS
    R0, R1 = noisy.R_w2c.astype(np.float64), res.sequence.R_w2c.astype(np.float64)
    assert not np.allclose(R0, R1, atol=1e-5)
    # smoother: the frame-to-frame rotation change (second difference) drops
    d2 = lambda R: np.abs(R[2:] - 2 * R[1:-1] + R[:-2]).mean()  # noqa: E731
    assert d2(R1) < 0.5 * d2(R0)


def test_exact_shaky_camera_metrics_not_worse_under_auto(scene):
    """On an exact hand-held camera, auto (untouched) is at least as good as forcing the low-pass."""
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.03, meta={"camera": GIVEN})
    Jgt = coco(body, clean)
    errs = {}
    for setting in ("auto", 0.0, 3.0):
        res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(iters=200), progress=False, postproc=False,
                                                     camera=CameraConfig(smoothing=setting)))
        errs[setting] = np.linalg.norm(coco(body, res.sequence) - Jgt, axis=-1).mean()
    init = np.linalg.norm(coco(body, noisy) - Jgt, axis=-1).mean()
    assert errs["auto"] < init
    assert errs["auto"] <= errs[0.0] + 1e-9, errs  # the same run: a given camera is not touched under auto
    assert errs["auto"] < errs[3.0], errs  # measured 8.7 vs 19.0 mm
