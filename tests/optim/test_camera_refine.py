"""Joint camera refinement (``RefineConfig.camera.refine``): per-frame camera corrections ε_t solved
with the body, only for a camera recovered from the HMR's roots."""
import numpy as np
import pytest
import torch

from htd_refine.body import pose_sequence
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import cues_from_joints_cam
from htd_refine.optim import CameraConfig, RefineConfig, SolverConfig, refine
from htd_refine.optim.camera import FROM_ROOTS, GIVEN, STATIC, camera_refine_active, smooth_camera
from htd_refine.optim.solver_lm import gn_system
from tests.helpers.solver import _problem
from tests.helpers.walks import coco, shaky_walk


@pytest.fixture(scope="module")
def recovered():
    """GT walk through a shaking camera; the init carries that camera without its shake (as a camera
    recovered from an over-smoothed in-camera root) and a noisy pose; cues from the true camera."""
    body = SkeletonBody("smpl")
    clean = shaky_walk()
    d = clean.torch()
    Jc = world_to_camera(torch.as_tensor(coco(body, clean)), d["R_w2c"].double(), d["t_w2c"].double())
    cues = cues_from_joints_cam(Jc.numpy(), clean.K, clean.fps)
    init = smooth_camera(clean, 3.0).replace(body_pose=shaky_walk(noise=0.01).body_pose, meta={"camera": FROM_ROOTS})
    return body, clean, init, cues


def test_active_rule():
    seq = shaky_walk(T=8)
    assert not camera_refine_active("auto", seq)  # unknown origin counts as given
    assert camera_refine_active("auto", seq.replace(meta={"camera": FROM_ROOTS}))
    assert not camera_refine_active("auto", seq.replace(meta={"camera": GIVEN}))
    assert not camera_refine_active("auto", seq.replace(meta={"camera": STATIC}))
    assert camera_refine_active("on", seq) and not camera_refine_active("off", seq.replace(meta={"camera": FROM_ROOTS}))
    with pytest.raises(ValueError):
        camera_refine_active("sometimes", seq)


def test_gn_system_with_camera_columns_matches_autograd():
    prob = _problem()
    prob.cam_weight = 1e4
    T = prob.T
    prob.x_init = torch.cat((prob.x_init, torch.zeros(T, 3, dtype=torch.float64)), 1)
    x = prob.x_init + 0.01 * torch.randn_like(prob.x_init)
    E, g, Hb = gn_system(prob, x, chunk=7)
    assert Hb.shape[-1] == 69 + 6 + 3
    xr = x.clone().requires_grad_(True)
    Et, terms = prob.energy(xr)
    Et.backward()
    assert "cam" in terms
    assert float(E) == pytest.approx(float(Et.detach()), rel=1e-12)
    assert torch.allclose(2 * g, xr.grad, rtol=1e-9, atol=1e-9 * float(xr.grad.abs().max()))
    # the camera block of the GN matrix: the velocity/keypoint rows see ε as a camera-frame shift
    assert float(Hb[:, 0, -3:, -3:].diagonal(dim1=-2, dim2=-1).min()) > prob.cam_weight / T


@pytest.mark.parametrize("solver,iters", [("lm", 300), ("adam", 300)])
def test_recovered_camera_refined_jointly_lowers_world_error(recovered, solver, iters):
    body, clean, init, cues = recovered
    g = pose_sequence(body, clean)
    errs = {}
    for setting in ("auto", "off"):
        res = refine(init, body, cues, RefineConfig(solver=SolverConfig(method=solver, iters=iters), progress=False,
                                                    camera=CameraConfig(refine=setting, smoothing=0)))
        o = pose_sequence(body, res.sequence)
        world = np.linalg.norm(o.joints.double().numpy() - g.joints.double().numpy(), axis=-1).mean()
        feet = np.linalg.norm(np.diff(o.feet.double().numpy() - g.feet.double().numpy(), axis=0), axis=-1).mean()
        errs[setting] = (world, feet)
        assert res.camera["camera_refined"] == (setting == "auto")
        if setting == "auto":  # the output carries the refined camera (rotation untouched)
            assert np.array_equal(res.sequence.R_w2c, init.R_w2c)
            assert not np.allclose(res.sequence.t_w2c, init.t_w2c, atol=1e-4)
            assert 1.0 < res.camera["camera_correction_rms_mm"] < 50.0
    # measured (lm / adam): world joint error 6.9 / 8.0 mm vs 16.4 without; frame-to-frame foot error
    # 4.5 / 5.2 vs 10.2 mm
    assert errs["auto"][0] < 0.7 * errs["off"][0], errs
    assert errs["auto"][1] < 0.7 * errs["off"][1], errs


@pytest.mark.parametrize("solver", ["lm", "adam"])
def test_given_camera_comes_back_bit_identical(solver):
    body = SkeletonBody("smpl")
    clean = shaky_walk()
    d = clean.torch()
    Jc = world_to_camera(torch.as_tensor(coco(body, clean)), d["R_w2c"].double(), d["t_w2c"].double())
    cues = cues_from_joints_cam(Jc.numpy(), clean.K, clean.fps)
    noisy = shaky_walk(noise=0.02, meta={"camera": GIVEN})
    outs = {}
    for setting in ("auto", "off"):
        res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(method=solver, iters=30), progress=False,
                                                     camera=CameraConfig(refine=setting)))
        assert not res.camera["camera_refined"]
        assert np.array_equal(res.sequence.R_w2c, noisy.R_w2c) and np.array_equal(res.sequence.t_w2c, noisy.t_w2c)
        outs[setting] = res.sequence
    for k in ("body_pose", "global_orient", "transl", "t_w2c"):  # auto on a given camera is exactly "off"
        assert np.array_equal(getattr(outs["auto"], k), getattr(outs["off"], k)), k


def test_bad_weight_is_refused(recovered):
    body, clean, init, cues = recovered
    with pytest.raises(ValueError, match="camera_refine_weight"):
        refine(init, body, cues, RefineConfig(solver=SolverConfig(iters=2), progress=False,
                                              camera=CameraConfig(refine_weight=0.0)))


def test_recovered_tripod_camera_is_not_refined(recovered):
    """A camera recovered from roots whose centre does not move is a tripod: nothing to recover, the
    result is the one of camera_refine="off" (on benchmark cells such cameras only lost FS)."""
    body, clean, init, cues = recovered
    T = init.num_frames
    still = init.replace(R_w2c=np.repeat(init.R_w2c[:1], T, 0), t_w2c=np.repeat(init.t_w2c[:1], T, 0))
    outs = {}
    for setting in ("auto", "off"):
        res = refine(still, body, cues, RefineConfig(solver=SolverConfig(iters=30), progress=False,
                                                     camera=CameraConfig(refine=setting, smoothing=0)))
        assert not res.camera["camera_refined"]
        outs[setting] = res.sequence
    short = RefineConfig(solver=SolverConfig(iters=2), progress=False)
    assert "static camera" in refine(still, body, cues, short).camera["camera_refine_skipped"]
    for k in ("body_pose", "global_orient", "transl", "t_w2c"):
        assert np.array_equal(getattr(outs["auto"], k), getattr(outs["off"], k)), k
    # "on" forces it
    assert refine(still, body, cues, RefineConfig(solver=SolverConfig(iters=2), progress=False,
                                                  camera=CameraConfig(refine="on"))).camera["camera_refined"]
