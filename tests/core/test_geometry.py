"""Camera/world root transforms (paper Sec. 3.1) and the closed-form extrinsics."""
import roma
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.core.geometry import extrinsics_from_roots, incam_to_world, invert_rigid, world_to_incam

torch.manual_seed(0)
T = 16


def random_case(dtype=torch.float64):
    go_c = roma.random_rotvec(T, dtype=dtype)
    transl_c = torch.randn(T, 3, dtype=dtype) + torch.tensor([0, 0, 4.0], dtype=dtype)
    R_c2w = roma.random_rotmat(T, dtype=dtype)
    t_c2w = torch.randn(T, 3, dtype=dtype)
    J0 = torch.tensor([0.0, -0.22, 0.03], dtype=dtype)
    return go_c, transl_c, R_c2w, t_c2w, J0


def rot_close(a, b, tol=1e-5):
    return (roma.rotvec_to_rotmat(a) - roma.rotvec_to_rotmat(b)).abs().max() < tol


def test_incam_world_round_trip():
    go_c, transl_c, R_c2w, t_c2w, J0 = random_case()
    go_w, transl_w = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0)
    R_w2c, t_w2c = invert_rigid(R_c2w, t_c2w)
    go_c2, transl_c2 = world_to_incam(go_w, transl_w, R_w2c, t_w2c, J0)
    assert rot_close(go_c, go_c2)
    assert (transl_c - transl_c2).abs().max() < 1e-5


def test_paper_equation():
    """τ_w = t_c + R_c(τ_c + t_root) − t_root and Γ_w = R_c Γ_c, written out."""
    go_c, transl_c, R_c2w, t_c2w, J0 = random_case()
    go_w, transl_w = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0)
    expect = t_c2w + torch.einsum("tij,tj->ti", R_c2w, transl_c + J0) - J0
    assert (transl_w - expect).abs().max() < 1e-10
    assert rot_close(go_w, roma.rotmat_to_rotvec(R_c2w @ roma.rotvec_to_rotmat(go_c)))


def test_extrinsics_from_roots_recovers_camera():
    go_c, transl_c, R_c2w, t_c2w, J0 = random_case()
    go_w, transl_w = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0)
    R_w2c, t_w2c = extrinsics_from_roots(go_w, transl_w, go_c, transl_c, J0)
    R_ref, t_ref = invert_rigid(R_c2w, t_c2w)
    assert (R_w2c - R_ref).abs().max() < 1e-5
    assert (t_w2c - t_ref).abs().max() < 1e-5


def test_body_joints_world_to_camera_match_incam():
    """Joints posed in the world and mapped to the camera = joints posed from in-camera parameters."""
    body = SkeletonBody("smplx").double()  # a non-zero rest pelvis makes the J0 terms matter
    go_c, transl_c, R_c2w, t_c2w, _ = random_case()
    J0 = body.rest_pelvis()
    pose = 0.3 * torch.randn(T, 63, dtype=torch.float64)
    go_w, transl_w = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0)
    R_w2c, t_w2c = invert_rigid(R_c2w, t_c2w)
    out_w = body(go_w, pose, transl_w)
    out_c = body(go_c, pose, transl_c)
    for name in ("joints", "coco17", "feet"):
        mapped = world_to_camera(getattr(out_w, name), R_w2c, t_w2c)
        assert (mapped - getattr(out_c, name)).abs().max() < 1e-5, name


def test_float32_batched_and_per_frame_J0():
    go_c, transl_c, R_c2w, t_c2w, J0 = random_case(torch.float32)
    J0t = J0.expand(T, 3)
    a = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0)
    b = incam_to_world(go_c, transl_c, R_c2w, t_c2w, J0t)
    assert (a[1] - b[1]).abs().max() < 1e-6
    assert a[0].dtype == torch.float32 and a[0].shape == (T, 3)
