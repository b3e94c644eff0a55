"""The open skeleton body: forward kinematics, gradients, the shipped (Anny-derived) asset, and
real GVHMR output driving it (skipped when the data folder is absent)."""
from __future__ import annotations

import importlib.util
import json
import math
import os
from pathlib import Path

import pytest
import torch

from htd_refine.body import SkeletonBody
from htd_refine.body.base import forward_kinematics
from htd_refine.body.skeleton import load_asset
from htd_refine.conventions import COCO17_NAMES, FAMILY_REST_PELVIS, SMPL_JOINT_NAMES, project
from htd_refine.data import data_dir

REPO = Path(__file__).resolve().parents[2]
DATA = data_dir()
DEMO = DATA / "hmr_outputs" / "gvhmr_demo1"
needs_demo = pytest.mark.skipif(
    not (DEMO / "hmr4d_results.pt").is_file(),
    reason=f"needs the real GVHMR output {DEMO}/hmr4d_results.pt (docs/data.md; set HTD_REFINE_DATA)")


@needs_demo
def test_gvhmr_params_drive_the_body():
    """Real GVHMR parameters: the world ones give a standing body on the ground, the in-camera ones land
    on ViTPose with the SMPL-X rest pelvis (and far off without it)."""
    _gvhmr_world_params_give_a_standing_body()
    _gvhmr_incam_params_reproject_onto_vitpose()


def _mirror_index(names) -> list[int]:
    names = list(names)
    swap = [n.replace("left", "LEFT").replace("right", "left").replace("LEFT", "right") for n in names]
    return [names.index(n) for n in swap]


def _rand_params(T, gen, dtype=torch.float64, scale=0.3):
    return (
        scale * torch.randn(T, 3, generator=gen, dtype=dtype),
        scale * torch.randn(T, 69, generator=gen, dtype=dtype),
        torch.randn(T, 3, generator=gen, dtype=dtype),
    )


# --------------------------------------------------------------------------- kinematics
def test_forward_kinematics_two_bones_by_hand():
    # Chain 0 -> 1 -> 2 along +x, unit bones; root turned 90° about z, joint 1 another 90°.
    rest = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], dtype=torch.float64)
    half_pi = math.pi / 2
    rotvecs = torch.tensor([[[0, 0, half_pi], [0, 0, half_pi], [0, 0, 0]]], dtype=torch.float64)
    root = torch.tensor([[1.0, 2.0, 3.0]], dtype=torch.float64)
    R, x = forward_kinematics(rotvecs, rest, (-1, 0, 1), root)
    # joint 1 = root + Rz(90)·(1,0,0) = root + (0,1,0); joint 2 = joint 1 + Rz(180)·(1,0,0).
    expected = torch.tensor([[[1.0, 2, 3], [1.0, 3, 3], [0.0, 3, 3]]], dtype=torch.float64)
    torch.testing.assert_close(x, expected, atol=1e-12, rtol=0)
    Rz180 = torch.diag(torch.tensor([-1.0, -1.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(R[0, 1], Rz180, atol=1e-12, rtol=0)
    torch.testing.assert_close(R[0, 2], Rz180, atol=1e-12, rtol=0)  # identity local rotation keeps the parent's


def test_forward_kinematics_per_frame_rest_joints():
    rest = torch.tensor([[[0.0, 0, 0], [0.0, 1, 0]], [[0.0, 0, 0], [0.0, 2, 0]]], dtype=torch.float64)
    rotvecs = torch.zeros(2, 2, 3, dtype=torch.float64)
    rotvecs[:, 0, 0] = math.pi / 2  # root 90° about x: +y goes to +z
    _, x = forward_kinematics(rotvecs, rest, (-1, 0), torch.zeros(2, 3, dtype=torch.float64))
    torch.testing.assert_close(
        x[:, 1], torch.tensor([[0.0, 0, 1], [0.0, 0, 2]], dtype=torch.float64), atol=1e-12, rtol=0
    )


def test_gradcheck_through_skeleton_body():
    body = SkeletonBody("smplx", dtype=torch.float64)
    assert body.num_betas > 0
    gen = torch.Generator().manual_seed(0)
    go, bp, tr = _rand_params(2, gen)
    betas = torch.randn(2, body.num_betas, generator=gen, dtype=torch.float64)
    params = [p.requires_grad_() for p in (go, bp, tr, betas)]

    def f(go, bp, tr, betas):
        out = body(go, bp, tr, betas)
        return out.joints, out.coco17, out.feet

    assert torch.autograd.gradcheck(f, params, eps=1e-6, atol=1e-6)


def test_batched_frames_match_single_frames():
    body = SkeletonBody("smpl", dtype=torch.float64)
    gen = torch.Generator().manual_seed(1)
    go, bp, tr = _rand_params(3, gen)
    betas = torch.randn(3, body.num_betas, generator=gen, dtype=torch.float64)
    out = body(go, bp, tr, betas)
    one = body(go[1:2], bp[1:2], tr[1:2], betas[1])
    torch.testing.assert_close(out.coco17[1:2], one.coco17)
    torch.testing.assert_close(out.feet[1:2], one.feet)


# --------------------------------------------------------------------------- the asset
def test_asset_loads_with_right_shapes():
    a = load_asset()
    assert torch.tensor(a["joints_rest"]).shape == (24, 3)
    assert torch.tensor(a["coco17_offset"]).shape == (17, 3)
    assert torch.tensor(a["feet_offset"]).shape == (4, 3)
    assert a["coco17_parent"] == [15, 15, 15, 15, 15, 16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8]
    assert a["feet_parent"] == [10, 7, 11, 8]
    S = len(a["shape"]["names"])
    assert 2 <= S <= 8 and a["shape"]["names"][0] == "stature"
    assert torch.tensor(a["shape"]["joints_dirs"]).shape == (S, 24, 3)
    assert torch.tensor(a["shape"]["coco17_dirs"]).shape == (S, 17, 3)
    assert torch.tensor(a["shape"]["feet_dirs"]).shape == (S, 4, 3)
    assert "Anny" in a["source"] and "CC0" in a["source"] and "Apache-2.0" in a["source"]
    assert 0.85 < a["pelvis_to_ground_m"] < 1.05
    torch.testing.assert_close(torch.tensor(a["joints_rest"][0]), torch.zeros(3))
    body = SkeletonBody()
    assert body.num_betas == S and body.shape_names[0] == "stature"


def test_asset_proportions_are_human():
    body = SkeletonBody("none", dtype=torch.float64)
    j = body.rest_joints()
    a = load_asset()
    coco = j[a["coco17_parent"]] + torch.tensor(a["coco17_offset"], dtype=torch.float64)
    feet = j[a["feet_parent"]] + torch.tensor(a["feet_offset"], dtype=torch.float64)
    n = {k: i for i, k in enumerate(SMPL_JOINT_NAMES)}
    assert 1.35 < float(j[n["head"], 1] - j[n["left_ankle"], 1]) < 1.65  # ankle to head joint
    assert 0.45 < float(j[n["head"], 1]) < 0.70  # pelvis to head joint
    assert 0.03 < float(j[n["left_hip"], 0]) < 0.14 and float(j[n["left_hip"], 1]) < 0
    span = float(j[n["left_wrist"], 0] - j[n["right_wrist"], 0])
    assert 1.1 < span < 1.5
    # T-pose: arms horizontal; feet below the ankles and forward of the heels; keypoints near their joints.
    assert abs(float(j[n["left_wrist"], 1] - j[n["left_shoulder"], 1])) < 0.05
    assert float(feet[0, 2]) > float(feet[1, 2]) and float(feet[:, 1].max()) < float(j[n["left_ankle"], 1])
    ground = -a["pelvis_to_ground_m"]
    assert float(feet[:, 1].min()) - ground > 0 and float(feet[:, 1].max()) - ground < 0.08
    assert float(coco[COCO17_NAMES.index("nose"), 2]) > 0.05  # the nose faces +z
    assert float((coco - j[a["coco17_parent"]]).norm(dim=-1).max()) < 0.15


def test_rest_body_is_left_right_symmetric():
    body = SkeletonBody("none", dtype=torch.float64)
    a = load_asset()
    flip = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
    for betas in (None, torch.tensor([1.0, -0.5, 0.3], dtype=torch.float64)):
        z = torch.zeros(1, 3, dtype=torch.float64)
        out = body(z, torch.zeros(1, 69, dtype=torch.float64), z, betas)
        torch.testing.assert_close(
            out.joints[0, _mirror_index(SMPL_JOINT_NAMES)] * flip, out.joints[0], atol=1e-9, rtol=0
        )
        torch.testing.assert_close(out.coco17[0, _mirror_index(COCO17_NAMES)] * flip, out.coco17[0], atol=1e-9, rtol=0)
        torch.testing.assert_close(out.feet[0, [2, 3, 0, 1]] * flip, out.feet[0], atol=1e-9, rtol=0)
    # Feet at one height: left and right foot points and ankles level.
    j = body.rest_joints()
    assert abs(float(j[7, 1] - j[8, 1])) < 1e-9
    feet = j[a["feet_parent"]] + torch.tensor(a["feet_offset"], dtype=torch.float64)
    assert abs(float(feet[0, 1] - feet[2, 1])) < 1e-9 and abs(float(feet[1, 1] - feet[3, 1])) < 1e-9


def test_stature_direction_increases_height():
    body = SkeletonBody("none", dtype=torch.float64)
    a = load_asset()

    def stature_proxy(betas):
        j = body.rest_joints(betas)
        feet = j[a["feet_parent"]] + torch.tensor(a["feet_offset"], dtype=torch.float64) + (
            0 if betas is None else torch.einsum("s,sjc->jc", betas, body.feet_dirs)
        )
        return float(j[15, 1] - feet[:, 1].min())

    e0 = torch.zeros(body.num_betas, dtype=torch.float64)
    e0[0] = 1.0
    gain = stature_proxy(e0) - stature_proxy(None)
    assert 0.04 < gain < 0.15  # one population std of stature is ~10 cm
    assert stature_proxy(-e0) < stature_proxy(None)
    # The other directions are mostly not stature.
    for k in range(1, body.num_betas):
        ek = torch.zeros_like(e0)
        ek[k] = 1.0
        assert abs(stature_proxy(ek) - stature_proxy(None)) < gain


def test_family_pelvis_and_transl():
    transl = torch.tensor([[0.3, -0.2, 2.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    zero = torch.zeros(2, 3, dtype=torch.float64)
    for family in ("smplx", "smpl", "none"):
        body = SkeletonBody(family, dtype=torch.float64)
        out = body(zero, torch.zeros(2, 63, dtype=torch.float64), transl)
        expected = torch.tensor(FAMILY_REST_PELVIS[family], dtype=torch.float64) + transl
        torch.testing.assert_close(out.joints[:, 0], expected, atol=1e-12, rtol=0)
        torch.testing.assert_close(body.rest_pelvis(), torch.tensor(FAMILY_REST_PELVIS[family], dtype=torch.float64))
        # with a shape too, the pelvis stays at the family's origin offset
        out_b = body(
            zero, torch.zeros(2, 63, dtype=torch.float64), transl, torch.ones(body.num_betas, dtype=torch.float64)
        )
        torch.testing.assert_close(out_b.joints[:, 0], expected, atol=1e-12, rtol=0)


def test_rotating_the_root_turns_the_whole_body_about_the_pelvis():
    body = SkeletonBody("smplx", dtype=torch.float64)
    z = torch.zeros(1, 3, dtype=torch.float64)
    rest = body(z, torch.zeros(1, 63, dtype=torch.float64), z)
    go = torch.tensor([[0.0, math.pi, 0.0]], dtype=torch.float64)  # turn to face -z
    turned = body(go, torch.zeros(1, 63, dtype=torch.float64), z)
    p = rest.joints[0, 0]
    R = torch.diag(torch.tensor([-1.0, 1.0, -1.0], dtype=torch.float64))
    torch.testing.assert_close(turned.coco17[0], (rest.coco17[0] - p) @ R.T + p, atol=1e-9, rtol=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    gen = torch.Generator().manual_seed(2)
    go, bp, tr = _rand_params(4, gen, dtype=torch.float32)
    cpu = SkeletonBody("smplx")(go, bp, tr, torch.ones(3))
    gpu = SkeletonBody("smplx", device="cuda")(go.cuda(), bp.cuda(), tr.cuda(), torch.ones(3, device="cuda"))
    torch.testing.assert_close(gpu.coco17.cpu(), cpu.coco17, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(gpu.feet.cpu(), cpu.feet, atol=1e-4, rtol=1e-4)


# --------------------------------------------------------------------------- the build script
def _load_script():
    spec = importlib.util.spec_from_file_location("build_skeleton_asset", REPO / "scripts" / "build_skeleton_asset.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # imports Anny lazily, so this works without it
    return mod


def test_script_helpers():
    m = _load_script()
    gen = torch.Generator().manual_seed(3)
    a, b = torch.randn(5, 3, generator=gen, dtype=torch.float64), torch.randn(5, 3, generator=gen, dtype=torch.float64)
    R = m.rotation_between(a, b)
    torch.testing.assert_close(
        R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(5, 3, 3), atol=1e-12, rtol=0
    )
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(5, dtype=torch.float64))
    Ra = (R @ a[..., None])[..., 0]
    torch.testing.assert_close(Ra / Ra.norm(dim=-1, keepdim=True), b / b.norm(dim=-1, keepdim=True))
    # Anny (Z up, facing -Y) → SMPL (y up, facing +z): Anny up → +y, Anny forward (-Y) → +z.
    torch.testing.assert_close(m.anny_to_smpl(torch.tensor([1.0, -2.0, 3.0])), torch.tensor([1.0, 3.0, 2.0]))
    # The table covers SMPL's joints; mirroring twice is the identity.
    assert list(m.SMPL_FROM_ANNY) == list(SMPL_JOINT_NAMES)
    rows = torch.randn(2, 24 * 3 + 17 * 3 + 4 * 3, generator=gen, dtype=torch.float64)
    torch.testing.assert_close(m.mirror_rows(m.mirror_rows(rows)), rows)
    assert json.loads(m.fmt_rows(torch.tensor([[0.123456789, -0.0]]))) == [[0.12346, 0.0]]


@pytest.mark.skipif(
    os.environ.get("HTD_REFINE_TEST_ANNY") != "1" or importlib.util.find_spec("anny") is None,
    reason="regenerating the asset needs Anny and minutes; set HTD_REFINE_TEST_ANNY=1",
)
def test_script_regenerates_the_shipped_asset(tmp_path):
    m = _load_script()
    out = tmp_path / "skeleton.json"
    assert m.main(["--out", str(out)]) == 0
    shipped = (REPO / "src" / "htd_refine" / "body" / "assets" / "skeleton_default.json").read_text()
    assert out.read_text() == shipped


# --------------------------------------------------------------------------- real GVHMR output
def _load_demo():
    res = torch.load(DEMO / "hmr4d_results.pt", weights_only=True)
    kp = torch.load(DEMO / "preprocess_vitpose.pt", weights_only=True)
    return res, kp


def _drive(body, params):
    p = {k: v.to(torch.float64) for k, v in params.items()}
    return body(p["global_orient"], p["body_pose"], p["transl"])


def _gvhmr_world_params_give_a_standing_body():
    res, _ = _load_demo()
    out = _drive(SkeletonBody("smplx", dtype=torch.float64), res["smpl_params_global"])
    for t in (out.joints, out.coco17, out.feet):
        assert torch.isfinite(t).all()
    ankle_to_head = out.joints[:, 15, 1] - out.joints[:, 7:9, 1].mean(1)
    assert 1.4 < float(ankle_to_head.median()) < 1.9
    foot_min = out.feet[..., 1].amin(1)  # the lowest foot point of each frame, world y up
    spread = float(foot_min.quantile(0.95) - foot_min.quantile(0.05))
    assert spread < 0.1, f"feet leave the ground plane: 5-95% spread {spread:.3f} m"


def _reprojection_px(family):
    res, kp = _load_demo()
    out = _drive(SkeletonBody(family, dtype=torch.float64), res["smpl_params_incam"])
    uv = project(out.coco17, res["K_fullimg"].to(torch.float64))
    err = (uv - kp[..., :2].to(torch.float64)).norm(dim=-1)[:, 5:17]
    ok = kp[:, 5:17, 2] > 0.5
    return float(err[ok].mean())


def _gvhmr_incam_params_reproject_onto_vitpose():
    e_smplx = _reprojection_px("smplx")
    e_none = _reprojection_px("none")
    print(f"mean reprojection error, COCO shoulders..ankles: smplx {e_smplx:.1f} px, none {e_none:.1f} px")
    assert e_smplx < 40
    assert e_none > 100
