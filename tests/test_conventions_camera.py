"""The one camera formula (issue 23): ``conventions.world_to_camera`` and ``conventions.project`` on NumPy and torch."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from htd_refine.conventions import camera_centres, project, world_to_camera
from htd_refine.core.geometry import rotmat


def _camera(T: int = 6, N: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    R = rotmat(rng.normal(scale=0.4, size=(T, 3)))
    t = rng.normal(size=(T, 3)) + [0.0, 0.0, 4.0]
    X = rng.normal(size=(T, N, 3))
    K = np.tile(np.array([[1100.0, 0.0, 640.0], [0.0, 1050.0, 360.0], [0.0, 0.0, 1.0]]), (T, 1, 1))
    return R, t, X, K


def test_world_to_camera_numpy_and_torch_agree_and_invert():
    R, t, X, _ = _camera()
    cam_np = world_to_camera(X, R, t)
    cam_t = world_to_camera(torch.from_numpy(X), torch.from_numpy(R), torch.from_numpy(t))
    assert isinstance(cam_np, np.ndarray) and isinstance(cam_t, torch.Tensor)
    np.testing.assert_allclose(cam_t.numpy(), cam_np, rtol=0, atol=1e-12)
    # X_cam = R X + t, written out per point
    np.testing.assert_allclose(cam_np[2, 3], R[2] @ X[2, 3] + t[2], atol=1e-12)
    # the camera centre maps to the camera origin
    C = camera_centres(R, t)
    np.testing.assert_allclose(world_to_camera(C, R, t), 0.0, atol=1e-12)


def test_world_to_camera_of_one_point_per_frame_matches_the_batched_form():
    R, t, X, _ = _camera()
    one = world_to_camera(X[:, 0], R, t)
    assert one.shape == (X.shape[0], 3)
    np.testing.assert_allclose(one, world_to_camera(X[:, :1], R, t)[:, 0], atol=1e-12)
    one_t = world_to_camera(torch.from_numpy(X[:, 0]), torch.from_numpy(R), torch.from_numpy(t))
    np.testing.assert_allclose(one_t.numpy(), one, atol=1e-12)


@pytest.mark.parametrize("full_k", [False, True])
def test_project_numpy_and_torch_agree(full_k):
    R, t, X, K = _camera()
    cam = world_to_camera(X, R, t)
    uv_np = project(cam, K, full_k=full_k)
    uv_t = project(torch.from_numpy(cam), torch.from_numpy(K), full_k=full_k)
    assert uv_np.shape == (X.shape[0], X.shape[1], 2)
    np.testing.assert_allclose(uv_t.numpy(), uv_np, rtol=0, atol=1e-9)
    # pinhole by hand, and (3,3) intrinsics broadcast over the frames
    np.testing.assert_allclose(uv_np[1, 2, 0], cam[1, 2, 0] / cam[1, 2, 2] * 1100.0 + 640.0, atol=1e-9)
    np.testing.assert_allclose(project(cam, K[0], full_k=full_k), uv_np, atol=1e-9)
    np.testing.assert_allclose(project(torch.from_numpy(cam), torch.from_numpy(K[0]), full_k=full_k).numpy(), uv_np,
                               atol=1e-9)


def test_the_two_pixel_formulas_agree_without_skew_and_differ_with_it():
    R, t, X, K = _camera()
    cam = world_to_camera(X, R, t)
    np.testing.assert_allclose(project(cam, K, full_k=True), project(cam, K), atol=1e-9)
    Ks = K.copy()
    Ks[:, 0, 1] = 50.0  # skew: only the whole matrix reads it
    d = project(cam, Ks, full_k=True)[..., 0] - project(cam, Ks)[..., 0]
    np.testing.assert_allclose(d, 50.0 * cam[..., 1] / cam[..., 2], atol=1e-9)


def test_depth_clamp_behaves_as_documented():
    K = np.tile(np.array([[1000.0, 0.0, 500.0], [0.0, 1000.0, 400.0], [0.0, 0.0, 1.0]]), (1, 1, 1))
    cam = np.array([[[0.2, 0.1, 2.0], [0.2, 0.1, 0.05], [0.2, 0.1, -3.0], [0.2, 0.1, np.nan]]])
    for lib in ("numpy", "torch"):
        c, k = (cam, K) if lib == "numpy" else (torch.from_numpy(cam), torch.from_numpy(K))
        clamp = np.asarray(project(c, k, 0.1))
        unit = np.asarray(project(c, k, 0.1, near="unit"))
        # in front of min_depth: divided by its own depth, whichever rule
        np.testing.assert_allclose(clamp[0, 0], [500.0 + 100.0, 400.0 + 50.0], atol=1e-9)
        np.testing.assert_allclose(unit[0, 0], clamp[0, 0], atol=1e-9)
        # at or behind min_depth: "clamp" divides by min_depth, "unit" by 1 m
        for j in (1, 2):
            np.testing.assert_allclose(clamp[0, j], [500.0 + 2000.0, 400.0 + 1000.0], atol=1e-9)
            np.testing.assert_allclose(unit[0, j], [500.0 + 200.0, 400.0 + 100.0], atol=1e-9)
        # a NaN depth stays NaN when clamped and becomes 1 m with "unit"
        assert np.isnan(clamp[0, 3]).all(), lib
        np.testing.assert_allclose(unit[0, 3], [700.0, 500.0], atol=1e-9)
    with pytest.raises(ValueError, match="near"):
        project(cam, K, near="drop")


def test_torch_projection_keeps_finite_gradients_behind_the_camera():
    cam = torch.tensor([[[0.3, -0.2, -1.0], [0.3, -0.2, 2.0]]], dtype=torch.float64, requires_grad=True)
    K = torch.tensor([[1000.0, 0.0, 500.0], [0.0, 1000.0, 400.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    project(cam, K).sum().backward()
    assert torch.isfinite(cam.grad).all()
    assert cam.grad[0, 0, 2] == 0.0  # clamped: the depth of a point behind the camera gets no gradient
