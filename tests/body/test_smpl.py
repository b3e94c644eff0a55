"""SMPLBody on synthetic model files: sparse path vs a dense reference LBS, file formats, safety."""
import os
import pickle
import struct

import numpy as np
import pytest
import scipy.sparse as sp
import torch

from htd_refine.body import make_body
from htd_refine.body.smpl import SMPLBody
from htd_refine.core.errors import InputError
from tests.helpers.smpl_makers import synthetic_model_arrays

FACE_IDS = (11, 22, 33, 44, 55)
FOOT_IDS = (66, 77, 88, 99)
N_OUT = {"smpl": 24, "smplh": 22, "smplx": 22}


# ---------------------------------------------------------------------------------------
# Reference: textbook LBS in numpy, all joints (hands/jaw/eyes at identity), all vertices
# ---------------------------------------------------------------------------------------
def rodrigues(r):
    theta = np.linalg.norm(r)
    if theta < 1e-12:
        return np.eye(3)
    k = r / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def parents_of(arr):
    kt = arr["kintree_table"].astype(np.int64)
    par = np.empty(kt.shape[1], np.int64)
    par[kt[1]] = np.where(kt[0] >= kt.shape[1], -1, kt[0])
    return par


def reference_lbs(arr, n_out, go, bp, tr, betas):
    """One frame: vertices (V,3), joints (n_out,3), global rotations (n_out,3,3)."""
    par = parents_of(arr)
    J = len(par)
    V = arr["v_template"].shape[0]
    S = len(betas)
    v_shaped = arr["v_template"] + arr["shapedirs"][:, :, :S] @ betas
    Jr = arr["J_regressor"] @ v_shaped
    rv = np.zeros((J, 3))
    rv[0] = go
    nb = min(len(bp) // 3, n_out - 1)
    rv[1 : 1 + nb] = bp.reshape(-1, 3)[:nb]
    R = np.stack([rodrigues(r) for r in rv])
    feat = (R[1:] - np.eye(3)).reshape(-1)
    v_posed = v_shaped + (arr["posedirs"].reshape(V * 3, -1) @ feat).reshape(V, 3)
    G = [None] * J
    for j in range(J):
        L = np.eye(4)
        L[:3, :3] = R[j]
        L[:3, 3] = Jr[j] + tr if j == 0 else Jr[j] - Jr[par[j]]
        G[j] = L if j == 0 else G[par[j]] @ L
    verts = np.zeros((V, 3))
    for j in range(J):
        A = G[j].copy()
        A[:3, 3] -= G[j][:3, :3] @ Jr[j]
        verts += arr["weights"][:, j : j + 1] * (v_posed @ A[:3, :3].T + A[:3, 3])
    joints = np.stack([g[:3, 3] for g in G])
    rots = np.stack([g[:3, :3] for g in G])
    return verts, joints[:n_out], rots[:n_out]


def reference_keypoints(verts, joints, coco_reg=None, face_ids=FACE_IDS, foot_ids=FOOT_IDS, mapping=None):
    if mapping is not None:
        verts = mapping @ verts
    if coco_reg is not None:
        coco = coco_reg @ verts
    else:
        coco = np.zeros((17, 3))
        coco[:5] = verts[list(face_ids)]
        for k, j in {5: 16, 6: 17, 7: 18, 8: 19, 9: 20, 10: 21, 11: 1, 12: 2, 13: 4, 14: 5, 15: 7, 16: 8}.items():
            coco[k] = joints[j]
    return coco, verts[list(foot_ids)]


# ---------------------------------------------------------------------------------------
# Py2-style pickles: py2 `str` opcodes, py2 module names, chumpy-like objects, scipy sparse
# ---------------------------------------------------------------------------------------
class Py2Pickler(pickle._Pickler):
    """Writes bytes and str as Python 2 ``str`` (BINSTRING) and py2 module names."""

    dispatch = pickle._Pickler.dispatch.copy()
    RENAMES = {
        "numpy._core.multiarray": "numpy.core.multiarray",
        "numpy.core.multiarray": "numpy.core.multiarray",
        "builtins": "__builtin__",
        "copyreg": "copy_reg",
        "scipy.sparse._csc": "scipy.sparse.csc",
    }

    def save_py2_str(self, obj):
        raw = obj.encode("latin1") if isinstance(obj, str) else obj
        if len(raw) < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([len(raw)]) + raw)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", len(raw)) + raw)

    dispatch[bytes] = save_py2_str
    dispatch[str] = save_py2_str

    def save_global(self, obj, name=None):
        module = self.RENAMES.get(obj.__module__, obj.__module__)
        self.write(pickle.GLOBAL + module.encode() + b"\n" + (name or obj.__qualname__).encode() + b"\n")
        self.memoize(obj)


class FakeCh:
    """Looks like chumpy.ch.Ch to a pickle: the array lives in __dict__['x']."""

    def __init__(self, x):
        self.__dict__["x"] = x


FakeCh.__module__ = "chumpy.ch"
FakeCh.__qualname__ = FakeCh.__name__ = "Ch"


def write_py2_pkl(path, arr):
    obj = {k: v for k, v in arr.items()}
    for k in ("v_template", "shapedirs", "posedirs", "weights"):
        obj[k] = FakeCh(arr[k])
    obj["J_regressor"] = sp.csc_matrix(arr["J_regressor"])
    obj["bs_style"] = "lbs"
    obj["lmk_faces_idx"] = np.arange(3)  # ignored extra
    with open(path, "wb") as fh:
        Py2Pickler(fh, protocol=2).dump(obj)


# ---------------------------------------------------------------------------------------
def random_params(T, n_pose, S, seed=1, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    go = torch.randn(T, 3, generator=g, dtype=dtype) * 0.8
    bp = torch.randn(T, n_pose, generator=g, dtype=dtype) * 0.4
    tr = torch.randn(T, 3, generator=g, dtype=dtype)
    betas = torch.randn(S, generator=g, dtype=dtype)
    return go, bp, tr, betas


def check_against_reference(body, arr, family, go, bp, tr, betas, mapping=None, coco_reg=None, tol=1e-5):
    out = body(go, bp, tr, betas)
    dense = body.vertices(go, bp, tr, betas)
    n = N_OUT[family]
    b = betas.detach().numpy() if betas is not None else np.zeros(0)
    for t in range(go.shape[0]):
        bt = b if b.ndim == 1 else b[t]
        verts, joints, rots = reference_lbs(
            arr, n, go[t].detach().numpy(), bp[t].detach().numpy(), tr[t].detach().numpy(), bt
        )
        coco, feet = reference_keypoints(verts, joints, coco_reg=coco_reg, mapping=mapping)
        np.testing.assert_allclose(out.joints[t].detach().numpy(), joints, atol=tol)
        np.testing.assert_allclose(out.rotmats[t].detach().numpy(), rots, atol=tol)
        np.testing.assert_allclose(out.coco17[t].detach().numpy(), coco, atol=tol)
        np.testing.assert_allclose(out.feet[t].detach().numpy(), feet, atol=tol)
        np.testing.assert_allclose(dense[t].detach().numpy(), verts, atol=tol)
    assert out.joints.shape == (go.shape[0], n, 3)
    assert out.coco17.shape == (go.shape[0], 17, 3) and out.feet.shape == (go.shape[0], 4, 3)


@pytest.mark.parametrize("family,n_pose", [("smpl", 69), ("smpl", 63), ("smplh", 63), ("smplx", 63)])
def test_sparse_path_matches_dense_reference_npz(tmp_path, family, n_pose):
    arr = synthetic_model_arrays(family, num_vertices=200, num_shape=10, seed=3)
    np.savez(tmp_path / "m.npz", **arr, lmk_bary_coords=np.zeros((3, 3)))
    body = SMPLBody(tmp_path / "m.npz", family=family, dtype=torch.float64,
                    foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    assert body.num_joints == N_OUT[family] and body.num_betas == 10
    assert body.num_sparse_vertices == 9  # 5 face + 4 feet: the sparse path skins only these
    go, bp, tr, betas = random_params(4, n_pose, 10)
    check_against_reference(body, arr, family, go, bp, tr, betas)
    # per-frame shapes, and fewer betas than the body has
    b_t = torch.randn(4, 6, dtype=torch.float64)
    check_against_reference(body, arr, family, go, bp, tr, b_t)


def test_py2_pkl_with_chumpy_and_sparse_regressor(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=150, num_shape=10, seed=5)
    write_py2_pkl(tmp_path / "basicModel.pkl", arr)
    raw = (tmp_path / "basicModel.pkl").read_bytes()
    assert b"chumpy.ch\nCh" in raw and b"scipy.sparse.csc\ncsc_matrix" in raw and b"numpy.core.multiarray" in raw
    body = SMPLBody(tmp_path / "basicModel.pkl", family="smpl", dtype=torch.float64,
                    foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    go, bp, tr, betas = random_params(3, 69, 10, seed=7)
    check_against_reference(body, arr, "smpl", go, bp, tr, betas)


def test_modern_pickle_also_loads(tmp_path):
    arr = synthetic_model_arrays("smplh", num_vertices=120, seed=2)
    obj = dict(arr, J_regressor=sp.csc_matrix(arr["J_regressor"]))
    with open(tmp_path / "m.pkl", "wb") as fh:
        pickle.dump(obj, fh, protocol=4)
    body = SMPLBody(tmp_path / "m.pkl", family="smplh", dtype=torch.float64,
                    foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    go, bp, tr, betas = random_params(2, 63, 10, seed=4)
    check_against_reference(body, arr, "smplh", go, bp, tr, betas)


def test_smplx_through_smplx2smpl_and_coco_regressor(tmp_path):
    arr = synthetic_model_arrays("smplx", num_vertices=250, num_shape=300, seed=9)
    assert arr["shapedirs"].shape[-1] == 400  # 300 shape + 100 expression, as SMPL-X v1.1
    np.savez(tmp_path / "smplx.npz", **arr)
    rng = np.random.default_rng(0)
    V_smpl = 200
    M = np.zeros((V_smpl, 250))
    for i in range(V_smpl):
        ids = rng.choice(250, 3, replace=False)
        M[i, ids] = rng.dirichlet(np.ones(3))
    Ms = torch.tensor(M).to_sparse()
    torch.save(Ms, tmp_path / "smplx2smpl_sparse.pt")
    reg = np.zeros((17, V_smpl))
    for k in range(17):
        ids = rng.choice(V_smpl, 4, replace=False)
        reg[k, ids] = rng.dirichlet(np.ones(4))
    torch.save(torch.tensor(reg, dtype=torch.float32), tmp_path / "smpl_coco17_J_regressor.pt")
    body = SMPLBody(tmp_path / "smplx.npz", family="smplx", coco_regressor=tmp_path / "smpl_coco17_J_regressor.pt",
                    smplx2smpl=tmp_path / "smplx2smpl_sparse.pt", dtype=torch.float64, foot_vertex_ids=FOOT_IDS)
    assert body.num_sparse_vertices < 250  # support only
    go, bp, tr, betas = random_params(3, 63, 10, seed=11)
    reg32 = torch.tensor(reg, dtype=torch.float32).double().numpy()
    check_against_reference(body, arr, "smplx", go, bp, tr, betas, mapping=M, coco_reg=reg32)
    # without a regressor: face vertex ids on the mapped SMPL surface, body keypoints from joints
    body2 = SMPLBody(tmp_path / "smplx.npz", family="smplx", smplx2smpl=tmp_path / "smplx2smpl_sparse.pt",
                     dtype=torch.float64, foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    check_against_reference(body2, arr, "smplx", go, bp, tr, betas, mapping=M)


def test_user_coco_regressor_file_is_honoured(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=200, seed=1)
    np.savez(tmp_path / "m.npz", **arr)
    reg = np.zeros((17, 200))
    reg[np.arange(17), np.arange(17) * 7 + 3] = 1.0
    reg[:, 150] += 0.5
    np.save(tmp_path / "J_regressor_coco.npy", reg)
    body = SMPLBody(tmp_path / "m.npz", coco_regressor=str(tmp_path / "J_regressor_coco.npy"),
                    dtype=torch.float64, foot_vertex_ids=FOOT_IDS)
    assert body.num_sparse_vertices == len(set(range(3, 120, 7)) | {150} | set(FOOT_IDS))
    go, bp, tr, betas = random_params(2, 69, 10, seed=2)
    check_against_reference(body, arr, "smpl", go, bp, tr, betas, coco_reg=reg)
    with pytest.raises(InputError, match="17 rows"):
        np.save(tmp_path / "bad.npy", reg[:16])
        SMPLBody(tmp_path / "m.npz", coco_regressor=tmp_path / "bad.npy", foot_vertex_ids=FOOT_IDS)


def test_zero_pose_zero_betas_gives_regressed_template(tmp_path):
    arr = synthetic_model_arrays("smplx", num_vertices=180, seed=4)
    np.savez(tmp_path / "m.npz", **arr)
    body = SMPLBody(tmp_path / "m.npz", family="smplx", dtype=torch.float64,
                    foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    T = 3
    tr = torch.tensor([[0.1, 0.2, 0.3], [1.0, 0.0, -1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    out = body(torch.zeros(T, 3, dtype=torch.float64), torch.zeros(T, 63, dtype=torch.float64), tr,
               betas=torch.zeros(10, dtype=torch.float64))
    expect = arr["J_regressor"][:22] @ arr["v_template"]
    np.testing.assert_allclose(out.joints.numpy(), expect[None] + tr.numpy()[:, None], atol=1e-10)
    np.testing.assert_allclose(out.rotmats.numpy(), np.broadcast_to(np.eye(3), (T, 22, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(
        out.feet.numpy(), arr["v_template"][list(FOOT_IDS)][None] + tr.numpy()[:, None], atol=1e-10
    )
    np.testing.assert_allclose(body.rest_joints().numpy(), expect, atol=1e-10)
    np.testing.assert_allclose(body.rest_pelvis().numpy(), expect[0], atol=1e-10)


def test_rest_joints_follow_betas(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=100, seed=8)
    np.savez(tmp_path / "m.npz", **arr)
    body = SMPLBody(tmp_path / "m.npz", dtype=torch.float64, foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    b = np.linspace(-1, 1, 10)
    expect = arr["J_regressor"] @ (arr["v_template"] + arr["shapedirs"] @ b)
    np.testing.assert_allclose(body.rest_joints(torch.tensor(b)).numpy(), expect, atol=1e-10)
    with pytest.raises(ValueError, match="10 shape coefficients"):
        body.rest_joints(torch.zeros(11))


def test_gradcheck_float64(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=40, num_shape=3, seed=6)
    np.savez(tmp_path / "m.npz", **arr)
    body = SMPLBody(tmp_path / "m.npz", num_betas=3, dtype=torch.float64,
                    foot_vertex_ids=(1, 2, 3, 4), face_vertex_ids=(5, 6, 7, 8, 9))
    go, bp, tr, betas = random_params(2, 69, 3, seed=3)
    inputs = tuple(x.clone().requires_grad_(True) for x in (go, bp, tr, betas))

    def f(go, bp, tr, betas):
        o = body(go, bp, tr, betas)
        return torch.cat([o.joints.reshape(-1), o.coco17.reshape(-1), o.feet.reshape(-1), o.rotmats.reshape(-1)])

    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5)


def test_float32_default_and_make_body(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=200, seed=10)
    np.savez(tmp_path / "m.npz", **arr)
    body = make_body("smpl", model_path=tmp_path / "m.npz", foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    assert isinstance(body, SMPLBody) and body.dtype == torch.float32 and body.family == "smpl"
    go, bp, tr, betas = random_params(3, 69, 10, dtype=torch.float32)
    out = body(go, bp, tr, betas)
    assert out.joints.dtype == torch.float32
    ref = SMPLBody(tmp_path / "m.npz", dtype=torch.float64, foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    out64 = ref(go.double(), bp.double(), tr.double(), betas.double())
    assert torch.allclose(out.coco17.double(), out64.coco17, atol=1e-5)


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_pickle_that_would_run_code_is_refused(tmp_path):
    arr = synthetic_model_arrays("smpl", num_vertices=50, seed=0)
    obj = dict(arr, bs_style=_Evil())
    with open(tmp_path / "evil.pkl", "wb") as fh:
        pickle.dump(obj, fh, protocol=2)
    with pytest.raises(InputError, match=r"evil\.pkl.*refusing.*system"):
        SMPLBody(tmp_path / "evil.pkl", foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)


def test_bad_files_name_the_field(tmp_path):
    arr = synthetic_model_arrays("smplx", num_vertices=120, seed=0)
    np.savez(tmp_path / "x.npz", **arr)
    with pytest.raises(InputError, match="55 joints.*'smplx'"):
        SMPLBody(tmp_path / "x.npz", family="smpl", foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    bad = dict(arr)
    del bad["weights"]
    np.savez(tmp_path / "noweights.npz", **bad)
    with pytest.raises(InputError, match="noweights.npz.*'weights'"):
        SMPLBody(tmp_path / "noweights.npz", family="smplx")
    bad = dict(arr, posedirs=arr["posedirs"][:, :, :-9])
    np.savez(tmp_path / "pd.npz", **bad)
    with pytest.raises(InputError, match="'posedirs'"):
        SMPLBody(tmp_path / "pd.npz", family="smplx")
    with pytest.raises(InputError, match="no such"):
        SMPLBody(tmp_path / "missing.pkl")
    # default id tables need a full-size mesh
    with pytest.raises(InputError, match="do not fit a mesh of 120"):
        SMPLBody(tmp_path / "x.npz", family="smplx")
    # an SMPL regressor on SMPL-X needs smplx2smpl
    np.save(tmp_path / "reg.npy", np.ones((17, 6890)) / 6890)
    with pytest.raises(InputError, match="smplx2smpl"):
        SMPLBody(tmp_path / "x.npz", family="smplx", coco_regressor=tmp_path / "reg.npy", foot_vertex_ids=FOOT_IDS)


def test_fk_from_rotmats_matches_base_and_vertices_chunking(tmp_path):
    import roma

    from htd_refine.body.base import forward_kinematics
    from htd_refine.body.lbs import fk_levels, fk_rotmats
    from htd_refine.conventions import SMPL_PARENTS

    rv = torch.randn(5, 24, 3, dtype=torch.float64)
    rest = torch.randn(5, 24, 3, dtype=torch.float64)
    root = torch.randn(5, 3, dtype=torch.float64)
    R0, x0 = forward_kinematics(rv, rest, SMPL_PARENTS, root)
    R1, x1 = fk_rotmats(roma.rotvec_to_rotmat(rv), rest, fk_levels(SMPL_PARENTS), root)
    assert torch.allclose(R0, R1) and torch.allclose(x0, x1)

    arr = synthetic_model_arrays("smplh", num_vertices=100, seed=12)
    np.savez(tmp_path / "m.npz", **arr)
    body = SMPLBody(tmp_path / "m.npz", family="smplh", dtype=torch.float64,
                    foot_vertex_ids=FOOT_IDS, face_vertex_ids=FACE_IDS)
    go, bp, tr, _ = random_params(5, 63, 10, seed=13)
    b_t = torch.randn(5, 10, dtype=torch.float64)
    assert torch.allclose(body.vertices(go, bp, tr, b_t, chunk=2), body.vertices(go, bp, tr, b_t))
    assert body.faces.shape[1] == 3 and body.vertices(go, bp, tr).shape == (5, 100, 3)
