"""End-to-end refinement on a synthetic walk made with the open SkeletonBody."""
import math

import numpy as np
import pytest
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import Cues, cues_from_joints_cam
from htd_refine.optim import RefineConfig, refine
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
    C = np.stack((4.0 + 0.3 * np.sin(2 * math.pi * 0.2 * t), 1.4 + 0.1 * np.sin(2 * math.pi * 0.3 * t), 0.8 * 1.1 * t - 0.5), -1)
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


def jitter3(J):
    return np.linalg.norm(J[3:] - 3 * J[2:-1] + 3 * J[1:-2] - J[:-3], axis=-1).mean()


def per_joint_error(J, J_ref):
    return np.linalg.norm(J - J_ref, axis=-1).mean()


FAST = dict(iters=300, solver="adam", progress=False)  # the paper's schedule (LM: tests/test_optim_solver.py)



@pytest.fixture(scope="module")
def walk():
    body = SkeletonBody("smpl")
    clean = make_walk(120)
    noisy = make_walk(120, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    return body, clean, noisy, exact_cues(body, clean)


def test_refine_with_exact_cues_cuts_jitter_and_error(walk):
    body, clean, noisy, cues = walk
    res = refine(noisy, body, cues, RefineConfig(**FAST))
    Jc, Jn, Jr = world_coco(body, clean), world_coco(body, noisy), world_coco(body, res.sequence)
    jit = jitter3(Jr) / jitter3(Jn)
    err = per_joint_error(Jr, Jc) / per_joint_error(Jn, Jc)
    assert jit <= 0.3, jit
    assert err <= 0.7, err
    # the energy went down and every term was logged at every iteration
    assert res.final_before_postproc["total"] < 0.05 * res.initial["total"]
    assert set(res.history) == {"total", "vel", "acc", "kp2d", "jerk", "reg"}
    assert all(len(v) == 300 for v in res.history.values())
    assert res.scale == 1.0 and res.iters == 300


def test_kp2d_only_does_not_hurt(walk):
    body, clean, noisy, cues = walk
    res = refine(noisy, body, cues.replace(vel=None, acc=None), RefineConfig(**FAST))
    Jc, Jn, Jr = world_coco(body, clean), world_coco(body, noisy), world_coco(body, res.sequence)
    assert per_joint_error(Jr, Jc) <= 1.05 * per_joint_error(Jn, Jc)
    assert "vel" not in res.history and "acc" not in res.history
    assert res.scale_info["reason"] == "no velocity cues"


def test_ablation_flags_drop_terms(walk):
    body, clean, noisy, cues = walk
    cfg = dict(iters=5, progress=False, postproc=False)
    assert "vel" not in refine(noisy, body, cues, RefineConfig(use_vel=False, **cfg)).final
    assert "acc" not in refine(noisy, body, cues, RefineConfig(use_acc=False, **cfg)).final
    r = refine(noisy, body, cues, RefineConfig(use_vel=False, use_acc=False, use_kp2d=False, **cfg))
    assert set(r.final) == {"jerk", "reg", "total"}


def test_iters_zero_returns_input(walk):
    body, clean, noisy, cues = walk
    res = refine(noisy, body, cues, RefineConfig(iters=0, postproc=False, progress=False))
    for name in ("global_orient", "body_pose", "transl", "t_w2c", "R_w2c"):
        assert np.array_equal(getattr(res.sequence, name), getattr(noisy, name)), name
    assert res.history["total"] == [] and res.final == res.initial


def test_scale_error_is_calibrated_and_reported(walk):
    from htd_refine.optim.scale import apply_scale

    body, clean, noisy, cues = walk
    wrong = apply_scale(clean, body.rest_pelvis().numpy(), 1.3)
    res = refine(wrong, body, cues, RefineConfig(iters=0, postproc=False, progress=False))
    assert res.scale == pytest.approx(1 / 1.3, rel=5e-3)
    np.testing.assert_allclose(res.sequence.t_w2c, clean.t_w2c, atol=0.02)
    off = refine(wrong, body, cues, RefineConfig(iters=0, postproc=False, progress=False, scale_calibration=False))
    assert off.scale == 1.0


def test_report_is_json_and_schedule(walk):
    import json

    body, clean, noisy, cues = walk
    res = refine(noisy, body, cues, RefineConfig(iters=12, solver="adam", progress=True, postproc=True))
    rep = json.loads(json.dumps(res.report()))
    assert rep["iters"] == 12 and rep["frames"] == 120 and "contact" in rep and rep["config"]["iters"] == 12
    cfg = RefineConfig()
    assert cfg.decay_iteration() == 1000
    assert cfg.lr_at(0) == pytest.approx(1e-4) and cfg.lr_at(9) == pytest.approx(1e-3)
    assert cfg.lr_at(999) == pytest.approx(1e-3) and cfg.lr_at(1000) == pytest.approx(1e-4)
    assert RefineConfig(iters=300).decay_iteration() == 200


def test_mismatched_cues_are_an_input_error(walk):
    from htd_refine.core.errors import InputError

    body, clean, noisy, cues = walk
    short = Cues(kp2d=cues.kp2d[:50], fps=30.0)
    with pytest.raises(InputError, match="50 frames, the sequence has 120"):
        refine(noisy, body, short, RefineConfig(iters=1, progress=False))
    with pytest.raises(InputError, match="fps"):
        refine(noisy, body, cues.replace(fps=25.0), RefineConfig(iters=1, progress=False))


def test_smplx_family_and_float64_device_cpu():
    body = SkeletonBody("smplx")
    clean = make_walk(40, family="smplx")
    noisy = make_walk(40, family="smplx", root_noise=0.01)
    cues = exact_cues(body, clean)
    res = refine(noisy, body, cues, RefineConfig(iters=20, progress=False, device="cpu", dtype=torch.float64))
    assert res.sequence.body_pose.shape == (40, 69) and res.sequence.transl.dtype == np.float32


def test_smooth_camera_lowers_camera_jitter_and_keeps_a_smooth_camera():
    import numpy as np

    from htd_refine.optim.camera import smooth_camera
    from htd_refine.sequence import MotionSequence

    T = 90
    rng = np.random.default_rng(0)
    t = np.arange(T) / 30.0
    C = np.stack([0.5 * t, np.full(T, 1.5), np.full(T, -4.0)], -1)
    yaw = 0.2 * t
    R = np.stack([np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]) for a in yaw])
    tw = -np.einsum("tij,tj->ti", R, C)
    noisy_C = C + rng.normal(0, 0.01, C.shape)
    seq = MotionSequence(global_orient=np.zeros((T, 3)), body_pose=np.zeros((T, 63)), transl=np.zeros((T, 3)),
                         R_w2c=R, t_w2c=-np.einsum("tij,tj->ti", R, noisy_C), K=np.eye(3), family="smplx")
    out = smooth_camera(seq, 3.0)
    centre = lambda s: -np.einsum("tji,tj->ti", s.R_w2c, s.t_w2c)  # noqa: E731
    third = lambda x: np.linalg.norm(x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3], axis=-1).mean()  # noqa: E731
    assert third(centre(out)) < 0.2 * third(centre(seq))
    np.testing.assert_allclose(centre(out)[10:-10], C[10:-10], atol=0.01)
    clean = seq.replace(t_w2c=tw)
    np.testing.assert_allclose(smooth_camera(clean, 3.0).R_w2c[5:-5], R[5:-5], atol=1e-3)
