"""The open skinned body (body/assets/body_mesh_default.npz): weights, closed outward surface, joints inside,
shape consistent with the skeleton, limbs that keep their volume when walking."""
import numpy as np
import pytest
import torch

from htd_refine.bench.retarget import synthetic_walk_params
from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.body.mesh import load_mesh_asset, skin, skinned_mesh
from htd_refine.conventions import SMPL_JOINT_NAMES
from htd_refine.sequence import MotionSequence


@pytest.fixture(scope="module")
def asset():
    return load_mesh_asset()


def winding_numbers(points, v, f):
    """Generalised winding number of each point (N,3) w.r.t. the triangle mesh (v, f): 1 inside, 0 outside."""
    a, b, c = (v[f[:, k]][None] - points[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("nfi,nfi->nf", a, b) * lc + np.einsum("nfi,nfi->nf", b, c) * la \
        + np.einsum("nfi,nfi->nf", c, a) * lb
    return 2 * np.arctan2(det, den).sum(1) / (4 * np.pi)


def test_weights_and_size(asset):
    V = len(asset["vertices"])
    assert 1000 <= V <= 8000, "a few thousand vertices"
    w, j = asset["joint_weights"], asset["joint_indices"]
    assert w.shape == (V, 4) and j.shape == (V, 4)
    assert np.all(w >= 0) and np.allclose(w.sum(1), 1.0, atol=1e-5)
    assert j.max() < 24
    assert asset["shape_dirs"].shape == (SkeletonBody().num_betas, V, 3)
    assert "Anny" in str(asset["source"]) and "CC0" in str(asset["source"])


def test_closed_and_outward(asset):
    v, f = asset["vertices"].astype(np.float64), asset["faces"].astype(np.int64)
    # closed and consistently oriented: every directed edge once, its reverse once
    e = np.concatenate((f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]))
    keys = e[:, 0] * len(v) + e[:, 1]
    assert len(np.unique(keys)) == len(keys), "a directed edge appears twice: orientation flips"
    assert set(keys) == set(e[:, 1] * len(v) + e[:, 0]), "an edge without its twin: the surface has a hole"
    # outward: positive volume, and a point 2 mm along each (sampled) face normal is outside
    vol = np.einsum("fi,fi->f", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
    assert 0.04 < vol < 0.12, f"body volume {vol * 1000:.1f} L"
    rng = np.random.default_rng(0)
    s = rng.choice(len(f), 400, replace=False)
    n = np.cross(v[f[s, 1]] - v[f[s, 0]], v[f[s, 2]] - v[f[s, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = v[f[s]].mean(1)
    out = winding_numbers(c + 0.002 * n, v, f)
    inn = winding_numbers(c - 0.002 * n, v, f)
    assert np.mean(out < 0.5) > 0.98 and np.mean(inn > 0.5) > 0.98


@pytest.mark.parametrize("beta", [None, ("stature", 2.0), ("stature", -2.0), ("pca1", 2.0), ("pca2", -2.0)])
def test_encloses_every_joint(beta):
    body = SkeletonBody()
    b = None
    if beta is not None:
        b = np.zeros(body.num_betas)
        b[body.shape_names.index(beta[0])] = beta[1]
    m = skinned_mesh(body, b)
    w = winding_numbers(m.rest_joints, m.vertices, m.faces)
    bad = [SMPL_JOINT_NAMES[j] for j in np.flatnonzero(w < 0.5)]
    assert not bad, f"joints outside the surface: {bad}"


def test_shape_moves_mesh_with_joints():
    body = SkeletonBody()
    m0 = skinned_mesh(body)
    b = np.zeros(body.num_betas)
    b[0] = 2.0  # +2 std of stature
    m1 = skinned_mesh(body, b)
    dj = (m1.rest_joints[15, 1] - m1.rest_joints[7, 1]) - (m0.rest_joints[15, 1] - m0.rest_joints[7, 1])
    dv = np.ptp(m1.vertices[:, 1]) - np.ptp(m0.vertices[:, 1])
    assert dj > 0.05 and 0.8 < dv / dj < 1.4, (dj, dv)
    # the surface near each joint follows it: the nearest vertices move about as the joint does
    for j in (4, 5, 18, 19, 7, 8):
        near = np.argsort(np.linalg.norm(m0.vertices - m0.rest_joints[j], axis=1))[:20]
        shift_v = (m1.vertices[near] - m0.vertices[near]).mean(0)
        shift_j = m1.rest_joints[j] - m0.rest_joints[j]
        assert np.linalg.norm(shift_v - shift_j) < 0.03, (
            SMPL_JOINT_NAMES[j],
            shift_v,
            shift_j,
        )  # at +2 std: ~14 cm taller


def _walk(T=60, fps=30.0):
    go, bp, tr = synthetic_walk_params(T, fps, np.random.default_rng(1))
    bp = bp.reshape(T, 21, 3).copy()
    t = np.arange(T) / fps
    bp[:, 3, 0] = 0.55 + 0.55 * np.sin(2 * np.pi * t)   # knees bend up to 63° (a walk's swing phase)
    bp[:, 4, 0] = 0.55 - 0.55 * np.sin(2 * np.pi * t)
    bp[:, 17, 1] = -0.8 * (0.5 + 0.5 * np.sin(2 * np.pi * t))  # elbows up to 46°
    bp[:, 18, 1] = 0.8 * (0.5 + 0.5 * np.cos(2 * np.pi * t))
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t_w2c = np.tile([0.0, 1.0, 5.0], (T, 1))
    K = np.array([[800.0, 0, 480], [0, 800.0, 270], [0, 0, 1]])
    return MotionSequence(global_orient=go, body_pose=bp.reshape(T, 63), transl=tr, R_w2c=R, t_w2c=t_w2c, K=K,
                          fps=fps, family="smpl", image_size=(960, 540))


def _segment_volumes(v, faces, owner, centres):
    """Per joint: signed volume of the cones from the joint to the faces it owns (rigid-invariant)."""
    out = np.zeros(len(centres))
    p = v[faces] - centres[owner][:, None]
    np.add.at(out, owner, np.einsum("fi,fi->f", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6)
    return out


def _arms_down(T=24, fps=30.0):
    """Arms lowered from the T-pose to 80° below it, swinging forward and back with the elbows bent (not one of the
    arm sweeps that scripts/body_mesh_weights.py fits the shoulder weights on)."""
    bp = np.zeros((T, 21, 3))
    a = np.linspace(0.0, 1.4, T)
    s = 0.4 * np.sin(np.linspace(0, 2 * np.pi, T) + 0.5)
    bp[:, 15, 2], bp[:, 16, 2] = -a, a  # shoulders (16, 17): about z lowers the T-pose arms
    bp[:, 15, 0], bp[:, 16, 0] = s, -s
    bp[:, 17, 1], bp[:, 18, 1] = -0.5, 0.5  # elbows
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    K = np.array([[800.0, 0, 480], [0, 800.0, 270], [0, 0, 1]])
    return MotionSequence(global_orient=np.zeros((T, 3)), body_pose=bp.reshape(T, 63), transl=np.zeros((T, 3)),
                          R_w2c=R, t_w2c=np.tile([0.0, 1.0, 5.0], (T, 1)), K=K, fps=fps, family="smpl",
                          image_size=(960, 540))


LIMBS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_shoulder",
         "right_shoulder", "left_elbow", "right_elbow")


@pytest.mark.parametrize("motion", [_walk, _arms_down])
def test_limbs_keep_volume(motion):
    """No limb collapses: every limb segment (thigh, shank, foot, upper arm, forearm) keeps its volume within 10 %
    of the rest (figures per segment: scripts/limb_volume_study.py)."""
    body = SkeletonBody()
    seq = motion()
    m = skinned_mesh(body)
    out = pose_sequence(body, seq)
    posed = skin(m, out.rotmats, out.joints)
    owner = np.array([np.bincount(m.joint_indices[f, 0], minlength=24).argmax() for f in m.faces])
    rest = _segment_volumes(m.vertices, m.faces, owner, m.rest_joints)
    J = out.joints.numpy()
    vol = np.array([_segment_volumes(posed[t], m.faces, owner, J[t]) for t in range(seq.num_frames)]) / rest - 1
    worst = np.abs(vol).max(0)
    bad = {n: f"{worst[SMPL_JOINT_NAMES.index(n)]:.1%}" for n in LIMBS if worst[SMPL_JOINT_NAMES.index(n)] >= 0.10}
    assert not bad, f"limb segments whose volume changes by 10 % or more: {bad}"
    # the torso segments the shoulders blend into do not take the loss instead
    torso = [SMPL_JOINT_NAMES.index(n) for n in ("left_collar", "right_collar", "spine3", "spine2")]
    assert worst[torso].max() < 0.15, {SMPL_JOINT_NAMES[j]: f"{worst[j]:.1%}" for j in torso}
    # and the skinned surface follows the skeleton: the posed mesh still encloses every joint
    for t in range(0, seq.num_frames, max(1, seq.num_frames // 4)):
        assert np.all(winding_numbers(J[t], posed[t], m.faces) > 0.5)


def test_smpl_family_uses_its_own_mesh():
    import inspect
    import tempfile
    from pathlib import Path

    from htd_refine.body.smpl import SMPLBody
    from tests.helpers.smpl_makers import synthetic_model_arrays

    sig = inspect.signature(synthetic_model_arrays)
    arrs = synthetic_model_arrays(**({"family": "smpl"} if "family" in sig.parameters else {}))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "model.npz"
        np.savez(p, **arrs)
        body = SMPLBody(p, family="smpl", foot_vertex_ids=[0, 1, 2, 3], face_vertex_ids=[4, 5, 6, 7, 8])
    m = skinned_mesh(body)
    assert m.num_vertices == body.num_vertices and m.joint_indices.shape[1] == 4
    assert np.allclose(m.joint_weights.sum(1), 1.0)
    seq = _walk(T=5)
    seq = seq.replace(body_pose=np.concatenate((seq.body_pose, np.zeros((5, 6))), 1))
    out = pose_sequence(body, seq)
    posed = skin(m, out.rotmats, out.joints)
    ref = body.vertices(*(torch.as_tensor(np.asarray(x), dtype=body.dtype)
                          for x in (seq.global_orient, seq.body_pose, seq.transl))).numpy()
    # LBS with 4 weights and no pose correctives: close to the model's own vertices, not equal
    assert np.median(np.linalg.norm(posed - ref, axis=-1)) < 0.05
