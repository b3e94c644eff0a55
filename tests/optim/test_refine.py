"""End-to-end refinement on a synthetic walk made with the open SkeletonBody."""

import numpy as np
import pytest
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.cues.cues import Cues
from htd_refine.optim import EnergyConfig, RefineConfig, ScaleConfig, SolverConfig, refine
from htd_refine.sequence import MotionSequence
from tests.helpers.walks import exact_cues, make_walk, per_joint_error, world_coco


def jitter3(J):
    return np.linalg.norm(J[3:] - 3 * J[2:-1] + 3 * J[1:-2] - J[:-3], axis=-1).mean()


FAST = dict(
    solver=SolverConfig(method="adam", iters=300), progress=False
)  # the paper's schedule (LM: tests/optim/test_solver_lm.py)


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
    cfg = dict(solver=SolverConfig(iters=5), progress=False, postproc=False)
    assert "vel" not in refine(noisy, body, cues, RefineConfig(energy=EnergyConfig(use_vel=False), **cfg)).final
    assert "acc" not in refine(noisy, body, cues, RefineConfig(energy=EnergyConfig(use_acc=False), **cfg)).final
    none = EnergyConfig(use_vel=False, use_acc=False, use_kp2d=False)
    r = refine(noisy, body, cues, RefineConfig(energy=none, **cfg))
    assert set(r.final) == {"jerk", "reg", "total"}


def test_iters_zero_returns_input(walk):
    body, clean, noisy, cues = walk
    res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(iters=0), postproc=False, progress=False))
    for name in ("global_orient", "body_pose", "transl", "t_w2c", "R_w2c"):
        assert np.array_equal(getattr(res.sequence, name), getattr(noisy, name)), name
    assert res.history["total"] == [] and res.final == res.initial


def test_scale_error_is_calibrated_and_reported(walk):
    from htd_refine.optim.scale import apply_scale

    body, clean, noisy, cues = walk
    wrong = apply_scale(clean, body.rest_pelvis().numpy(), 1.3)
    res = refine(wrong, body, cues, RefineConfig(solver=SolverConfig(iters=0), postproc=False, progress=False))
    assert res.scale == pytest.approx(1 / 1.3, rel=5e-3)
    np.testing.assert_allclose(res.sequence.t_w2c, clean.t_w2c, atol=0.02)
    off = refine(
        wrong,
        body,
        cues,
        RefineConfig(
            solver=SolverConfig(iters=0), postproc=False, progress=False, scale=ScaleConfig(calibration=False)
        ),
    )
    assert off.scale == 1.0


def test_report_is_json_and_schedule(walk):
    import json

    body, clean, noisy, cues = walk
    res = refine(
        noisy, body, cues, RefineConfig(solver=SolverConfig(iters=12, method="adam"), progress=True, postproc=True)
    )
    rep = json.loads(json.dumps(res.report()))
    assert rep["iters"] == 12 and rep["frames"] == 120 and "contact" in rep and rep["config"]["iters"] == 12
    cfg = RefineConfig().solver
    assert cfg.decay_iteration() == 1000
    assert cfg.lr_at(0) == pytest.approx(1e-4) and cfg.lr_at(9) == pytest.approx(1e-3)
    assert cfg.lr_at(999) == pytest.approx(1e-3) and cfg.lr_at(1000) == pytest.approx(1e-4)
    assert SolverConfig(iters=300).decay_iteration() == 200


def test_mismatched_cues_are_an_input_error(walk):
    from htd_refine.core.errors import InputError

    body, clean, noisy, cues = walk
    short = Cues(kp2d=cues.kp2d[:50], fps=30.0)
    with pytest.raises(InputError, match="50 frames, the sequence has 120"):
        refine(noisy, body, short, RefineConfig(solver=SolverConfig(iters=1), progress=False))
    with pytest.raises(InputError, match="fps"):
        refine(noisy, body, cues.replace(fps=25.0), RefineConfig(solver=SolverConfig(iters=1), progress=False))


def test_smplx_family_and_float64_device_cpu():
    body = SkeletonBody("smplx")
    clean = make_walk(40, family="smplx")
    noisy = make_walk(40, family="smplx", root_noise=0.01)
    cues = exact_cues(body, clean)
    res = refine(
        noisy,
        body,
        cues,
        RefineConfig(solver=SolverConfig(iters=20), progress=False, device="cpu", dtype=torch.float64),
    )
    assert res.sequence.body_pose.shape == (40, 69) and res.sequence.transl.dtype == np.float32


def test_smooth_camera_lowers_camera_jitter_and_keeps_a_smooth_camera():
    import numpy as np

    from htd_refine.optim.camera import smooth_camera

    T = 90
    rng = np.random.default_rng(0)
    t = np.arange(T) / 30.0
    C = np.stack([0.5 * t, np.full(T, 1.5), np.full(T, -4.0)], -1)
    yaw = 0.2 * t
    R = np.stack([np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]) for a in yaw])
    tw = -np.einsum("tij,tj->ti", R, C)
    noisy_C = C + rng.normal(0, 0.01, C.shape)
    seq = MotionSequence(
        global_orient=np.zeros((T, 3)),
        body_pose=np.zeros((T, 63)),
        transl=np.zeros((T, 3)),
        R_w2c=R,
        t_w2c=-np.einsum("tij,tj->ti", R, noisy_C),
        K=np.eye(3),
        family="smplx",
    )
    out = smooth_camera(seq, 3.0)
    centre = lambda s: -np.einsum("tji,tj->ti", s.R_w2c, s.t_w2c)  # noqa: E731
    third = lambda x: np.linalg.norm(x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3], axis=-1).mean()  # noqa: E731
    assert third(centre(out)) < 0.2 * third(centre(seq))
    np.testing.assert_allclose(centre(out)[10:-10], C[10:-10], atol=0.01)
    clean = seq.replace(t_w2c=tw)
    np.testing.assert_allclose(smooth_camera(clean, 3.0).R_w2c[5:-5], R[5:-5], atol=1e-3)
