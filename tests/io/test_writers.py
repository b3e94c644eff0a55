"""Writers: GVHMR/WHAM replacement files, AMASS npz (z-up), BVH export and re-import."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody
from htd_refine.conventions import SMPL_JOINT_NAMES
from htd_refine.core.geometry import invert_rigid, rotmat
from htd_refine.data import data_dir
from htd_refine.io.readers import read_input
from htd_refine.io.writers import export_bvh, read_smpl_bvh, write_amass, write_gvhmr, write_output, write_wham
from htd_refine.io.writers.amass import R_YUP_TO_ZUP
from htd_refine.mocap.bvh import load_bvh
from htd_refine.sequence import MotionSequence

DATA = data_dir()
GVHMR_DEMOS = (
    sorted((DATA / "hmr_outputs").glob("gvhmr_demo*/hmr4d_results.pt")) if (DATA / "hmr_outputs").is_dir() else []
)


def make_seq(family="smplx", T=30, seed=0) -> MotionSequence:
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 30.0
    nj = 23 if family == "smpl" else 21
    go = np.stack([0.3 * np.sin(3 * t), 1.0 + t, 0.2 * np.cos(2 * t)], -1)
    tr = np.stack([t, 1.0 + 0.05 * np.sin(6 * t), -0.5 * t], -1)
    R, tc = invert_rigid(rotmat(np.tile([np.pi, 0.1, 0.0], (T, 1))), np.tile([0.0, 1.5, -4.0], (T, 1)))
    K = np.array([[1000.0, 0, 360], [0, 1000.0, 640], [0, 0, 1]])
    return MotionSequence(
        global_orient=go.astype(np.float32), body_pose=(0.3 * rng.standard_normal((T, nj * 3))).astype(np.float32),
        transl=tr.astype(np.float32), R_w2c=R.astype(np.float32), t_w2c=tc.astype(np.float32), K=K.astype(np.float32),
        fps=30.0, family=family, betas=(0.1 * rng.standard_normal(10)).astype(np.float32), image_size=(720, 1280),
        meta={"source": "synthetic"},
    )


def joints(seq_or_params, family, body=None):
    body = body or SkeletonBody(family)
    if isinstance(seq_or_params, MotionSequence):
        d = seq_or_params.torch()
        go, bp, tr = d["global_orient"], d["body_pose"], d["transl"]
    else:
        go, bp, tr = (torch.as_tensor(np.asarray(a), dtype=torch.float32) for a in seq_or_params)
    return body(go, bp, tr).joints.numpy()


def test_gvhmr_writer_round_trip(tmp_path):
    seq = make_seq()
    out = write_gvhmr(tmp_path / "hmr4d_results.pt", seq)
    d = torch.load(out, weights_only=True)
    assert d["smpl_params_global"]["body_pose"].shape == (30, 63) and d["smpl_params_global"]["betas"].shape == (30, 10)
    assert d["smpl_params_global"]["transl"].dtype == torch.float32
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = read_input(out)
    assert np.allclose(back.transl, seq.transl, atol=1e-5) and np.allclose(back.R_w2c, seq.R_w2c, atol=1e-5)
    assert np.allclose(back.t_w2c, seq.t_w2c, atol=1e-5)
    with pytest.raises(ValueError, match="SMPL-X"):
        write_gvhmr(tmp_path / "x.pt", make_seq("smpl"))
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temp files left behind


def test_wham_writer_round_trip(tmp_path):
    pytest.importorskip("joblib")
    seq = make_seq("smpl")
    out = write_wham(tmp_path / "wham_output.pkl", seq)
    with pytest.warns(UserWarning, match="no intrinsics"):
        back = read_input(out)
    assert np.allclose(back.transl, seq.transl, atol=1e-5) and np.allclose(back.body_pose, seq.body_pose)
    assert np.allclose(back.R_w2c, seq.R_w2c, atol=1e-5) and np.allclose(back.t_w2c, seq.t_w2c, atol=1e-5)


@pytest.mark.parametrize("family,dim", [("smplx", 165), ("smpl", 72)])
def test_amass_z_up(tmp_path, family, dim):
    seq = make_seq(family)
    path = write_amass(tmp_path / "motion_amass.npz", seq)
    with np.load(path, allow_pickle=False) as z:
        assert z["poses"].shape == (30, dim) and z["trans"].shape == (30, 3)
        assert str(z["surface_model_type"]) == family and str(z["gender"]) == "neutral"
        assert float(z["mocap_framerate"]) == 30.0
        poses, trans = z["poses"], z["trans"]
    n = 69 if family == "smpl" else 63
    jz = joints((poses[:, :3], poses[:, 3:3 + n], trans), family)
    jy = joints(seq, family)
    assert np.abs(jz - jy @ R_YUP_TO_ZUP.T).max() < 1e-5  # the same body, rotated +90° about x
    assert np.all(jz[:, 15, 2] > jz[:, 7, 2])  # head above ankle along +z


@pytest.mark.parametrize("family,units", [("smpl", "cm"), ("smplx", "cm"), ("smplx", "m")])
def test_bvh_round_trip(tmp_path, family, units):
    seq = make_seq(family)
    path = export_bvh(tmp_path / "out.bvh", seq, units=units)
    go, bp, tr, fps = read_smpl_bvh(path, family=family)
    assert fps == 30.0
    J = 24 if family == "smpl" else 22
    j0 = joints(seq, family)[:, :J]
    j1 = joints((go, bp, tr), family)[:, :J]
    assert np.abs(j0 - j1).max() < 1e-3
    clip = load_bvh(path)  # the generic BVH reader sees the same joints
    idx = [clip.joint_names.index(n) for n in SMPL_JOINT_NAMES[:J]]
    assert np.abs(clip.positions[:, idx] - j0).max() < 1e-3


def test_write_output_dispatch(tmp_path):
    seq = make_seq()
    assert write_output(tmp_path / "a.bvh", seq).read_text().startswith("HIERARCHY")
    write_output(tmp_path / "a_amass.npz", seq)
    with np.load(tmp_path / "a_amass.npz") as z:
        assert "poses" in z.files
    write_output(tmp_path / "a.npz", seq)
    with np.load(tmp_path / "a.npz") as z:
        assert "global_orient" in z.files
    with pytest.raises(ValueError, match="unknown output format"):
        write_output(tmp_path / "a.xyz", seq, to="obj")  # fbx is a format now (issue 20)


@pytest.fixture(params=GVHMR_DEMOS or ["self-made"], ids=lambda p: getattr(getattr(p, "parent", None), "name", p))
def gvhmr_path(request, tmp_path):
    """Each real GVHMR demo output, or (fresh clone, no ../shared) a self-made one (tests/helpers/selfmade.py)."""
    if request.param == "self-made":
        from tests.helpers.selfmade import gvhmr_folder

        return gvhmr_folder(tmp_path / "gvhmr")
    return request.param


def test_real_gvhmr_identity_write_and_bvh(tmp_path, gvhmr_path):
    path = gvhmr_path
    seq = read_input(path)  # identity "refine": the read sequence itself
    out = write_gvhmr(tmp_path / "hmr4d_results.pt", seq, template=path)
    orig, new = torch.load(path, weights_only=True), torch.load(out, weights_only=True)
    assert set(orig) == set(new)
    for key in ("smpl_params_global", "smpl_params_incam"):
        assert set(orig[key]) == set(new[key])
        for k, v in orig[key].items():
            assert new[key][k].shape == v.shape and new[key][k].dtype == v.dtype, (key, k)
            assert (new[key][k] - v).abs().max() < 1e-4, (key, k)
    assert torch.equal(orig["K_fullimg"], new["K_fullimg"])
    bvh = export_bvh(tmp_path / "out.bvh", seq)
    go, bp, tr, _ = read_smpl_bvh(bvh, family="smplx")
    assert np.abs(joints(seq, "smplx")[:, :22] - joints((go, bp, tr), "smplx")[:, :22]).max() < 1e-3
