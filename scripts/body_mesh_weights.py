"""Step 6 of ``scripts/build_body_mesh.py``: refit the open body's skinning weights around the shoulders so that
linear blend skinning keeps each segment's volume when the arms come down from the T-pose rest.

Why: bound in the T-pose, Anny's weights summed per SMPL segment fold the armpit in as the arm is lowered
(plain 4-weight LBS, the only skinning glTF and FBX have): the upper-arm segment lost up to 25 % and the collar's
up to 38 % of their volume on the walk of tests/body/test_mesh.py. The skeleton stays SMPL's 24 joints and the rest
mesh stays Anny's T-posed mesh; only the 4 weights of the vertices that carry collar or shoulder weight change.

What: for those vertices, the weights on their 4 existing joints (softmax of logits, so non-negative and summing
to 1) minimise, over arm sweeps (:func:`training_poses`: arms lowered to 90°, raised 70°, swung forward 90° and back
50°, elbows bent; the walk of the tests is *not* among them, it is the held-out check):

* the segment volumes' change (the measure of the tests: cones from each joint to the faces whose vertices are
  mostly weighted on it first), squared beyond :data:`VOLUME_SLACK` and a little below it, on every segment of the
  upper body and the limbs;
* the edges' stretch against the rest (as rigid as possible, so the volume is not kept by crumpling the surface);
* the weights' gradient along the surface (smooth weights) and their change from Anny's;
* a hinge that keeps each vertex's first joint its largest weight, so every face keeps its segment.

Adam, a fixed number of steps from Anny's weights, one thread: deterministic for a given torch build.
"""
from __future__ import annotations

import numpy as np
import torch

#: Collars and shoulders (SMPL joint ids 13, 14, 16, 17): vertices weighted on any of them are refitted.
ARM_JOINTS = (13, 14, 16, 17)
#: Segments whose volume is held: hips, knees, spine, neck, collars, shoulders, elbows.
HELD_SEGMENTS = (1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 16, 17, 18, 19)
VOLUME_SLACK = 0.04  # a segment's volume may change this much (fraction) before the main penalty starts
STEPS, LEARNING_RATE = 300, 0.05
W_STRETCH, W_SMOOTH, W_ANCHOR, W_ORDER = 3.0, 10.0, 0.1, 100.0
ORDER_MARGIN = 0.05  # the first joint's weight stays this much above every other
#: Joints a refitted vertex may take in its unused (zero-weight) slots, by side (+x is the subject's left), in order.
CANDIDATES = {1: (16, 13, 9, 18, 12, 6), -1: (17, 14, 9, 19, 12, 6)}


def _sweep(body, bp: np.ndarray):
    """Global rotations (T,24,3,3) and positions (T,24,3) of the open body under body_pose (T,21,3), root fixed."""
    from htd_refine.body import pose_sequence
    from htd_refine.sequence import MotionSequence

    T = len(bp)
    seq = MotionSequence(global_orient=np.zeros((T, 3)), body_pose=bp.reshape(T, 63), transl=np.zeros((T, 3)),
                         R_w2c=np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1)), t_w2c=np.tile([0.0, 1.0, 5.0], (T, 1)),
                         K=np.array([[800.0, 0, 480], [0, 800.0, 270], [0, 0, 1]]), fps=30.0, family="smpl",
                         image_size=(960, 540))
    out = pose_sequence(body, seq)
    return out.rotmats.double().numpy(), out.joints.double().numpy()


def training_poses(body):
    """Arm sweeps (rotations (T,24,3,3), positions (T,24,3)): lowered with swing and elbow bend, raised, forward,
    back. Axis-angle body_pose about z lowers/raises the arms of the T-pose, about y swings them forward/back."""
    Rs, Xs = [], []
    for a_max, swing, elbow in ((np.pi / 2, 0.5, 0.0), (1.4, -0.6, 0.8), (1.0, 0.3, 0.4)):
        bp = np.zeros((30, 21, 3))
        a = np.linspace(-0.3, a_max, 30)
        s = swing * np.sin(np.linspace(0, 3 * np.pi, 30))
        bp[:, 15, 2], bp[:, 16, 2], bp[:, 15, 0], bp[:, 16, 0] = -a, a, s, -s
        bp[:, 17, 1], bp[:, 18, 1] = -elbow, elbow
        R, X = _sweep(body, bp)
        Rs.append(R)
        Xs.append(X)
    for axis, amp in ((2, 1.2), (1, 1.6), (1, -0.9)):
        bp = np.zeros((16, 21, 3))
        a = np.linspace(amp, 0, 16)
        bp[:, 15, axis], bp[:, 16, axis] = (a, -a) if axis == 2 else (-a, a)
        R, X = _sweep(body, bp)
        Rs.append(R)
        Xs.append(X)
    # every second frame: the sweeps are smooth, and this halves the cost
    return np.concatenate(Rs)[::2], np.concatenate(Xs)[::2]


def segment_owner(joint_indices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) the joint that most of each face's vertices are weighted on first (the tests' segments)."""
    return np.array([np.bincount(f, minlength=24).argmax() for f in joint_indices[faces, 0]])


def segment_volumes(v, faces, owner, centres):
    """(J,) per joint, the signed volume of the cones from the joint to the faces it owns (rigid-invariant);
    numpy (V,3) or torch (T,V,3) with centres (T,J,3)."""
    if isinstance(v, np.ndarray):
        p = v[faces] - centres[owner][:, None]
        out = np.zeros(len(centres))
        np.add.at(out, owner, np.einsum("fi,fi->f", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6)
        return out
    q = v[:, faces] - centres[:, owner][:, :, None]
    cv = (q[:, :, 0] * torch.cross(q[:, :, 1], q[:, :, 2], dim=-1)).sum(-1) / 6
    return torch.zeros(v.shape[0], centres.shape[1], dtype=cv.dtype).index_add_(1, owner, cv)


def _edges(faces: np.ndarray) -> np.ndarray:
    return np.unique(np.sort(np.concatenate((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]])), 1), axis=0)


def _fill_slots(V, idx, w0, sel, pelvis_x: float) -> np.ndarray:
    """Joint indices with the unused (zero-weight) slots of the vertices ``sel`` given to :data:`CANDIDATES` of their
    side (top-4 truncation fills them with whatever joints come first, e.g. the pelvis and the hips)."""
    idx = idx.copy()
    for v in sel:
        have = set(idx[v][w0[v] > 0].tolist())
        free = [c for c in CANDIDATES[1 if V[v, 0] >= pelvis_x else -1] if c not in have]
        for k in np.flatnonzero(w0[v] <= 0):
            idx[v, k] = free.pop(0)
    return idx


def refit_weights(vertices, faces, joint_indices, joint_weights, rest_joints, R, X, steps: int = STEPS):
    """Refitted (joint indices (V,4), weights (V,4), largest first) of the rest mesh ``vertices`` (V,3, the frame
    of ``rest_joints`` (24,3), metres) over the poses (R (T,24,3,3) global rotations, X (T,24,3) joint positions)."""
    V = np.asarray(vertices, np.float64)
    w0 = np.asarray(joint_weights, np.float64)
    owner = segment_owner(np.asarray(joint_indices, np.int64), faces)
    sel = np.flatnonzero((np.isin(joint_indices, ARM_JOINTS) & (w0 > 1e-3)).any(1))
    idx = _fill_slots(V, np.asarray(joint_indices, np.int64), w0, sel, float(rest_joints[0, 0]))
    t = X - np.einsum("tjab,jb->tja", R, rest_joints)
    P = torch.tensor(np.einsum("tvkab,vb->tvka", R[:, idx[sel]], V[sel]) + t[:, idx[sel]])  # (T,S,4,3) rigid images
    posed_fixed = torch.tensor(np.einsum("vk,tvka->tva", w0, np.einsum("tvkab,vb->tvka", R[:, idx], V) + t[:, idx]))
    fo, ow, Xt = torch.tensor(faces, dtype=torch.int64), torch.tensor(owner), torch.tensor(X)
    held = list(HELD_SEGMENTS)
    ref = torch.tensor(segment_volumes(V, faces, owner, rest_joints))[held]
    E = _edges(faces)
    near = np.zeros(len(V), bool)
    near[sel] = True
    E = torch.tensor(E[near[E].any(1)])
    l0 = torch.linalg.norm(torch.tensor(V)[E[:, 0]] - torch.tensor(V)[E[:, 1]], dim=-1)
    logit0 = torch.tensor(np.log(np.maximum(w0[sel], 1e-4)))
    w_anny = torch.softmax(logit0, 1)
    logit = logit0.clone().requires_grad_(True)
    sel_t, idx_sel = torch.tensor(sel), torch.tensor(idx[sel])
    dense_fixed = torch.zeros(len(V), 24, dtype=torch.float64).scatter_add(1, torch.tensor(idx), torch.tensor(w0))
    opt = torch.optim.Adam([logit], lr=LEARNING_RATE)
    for _ in range(steps):
        w = torch.softmax(logit, 1)
        posed = posed_fixed.clone()
        posed[:, sel_t] = (w[None, :, :, None] * P).sum(2)
        rel = segment_volumes(posed, fo, ow, Xt)[:, held] / ref - 1
        l_vol = 1000 * (torch.relu(rel.abs() - VOLUME_SLACK) ** 2).mean() + 10 * (rel ** 2).mean()
        stretch = torch.linalg.norm(posed[:, E[:, 0]] - posed[:, E[:, 1]], dim=-1) / l0 - 1
        dense = dense_fixed.clone()
        dense[sel_t] = torch.zeros(len(sel), 24, dtype=w.dtype).scatter_add(1, idx_sel, w)
        loss = (l_vol + W_STRETCH * (stretch ** 2).mean()
                + W_SMOOTH * 1e-4 * (((dense[E[:, 0]] - dense[E[:, 1]]) ** 2).sum(1) / l0 ** 2).mean()
                + W_ANCHOR * ((w - w_anny) ** 2).sum(1).mean()
                + W_ORDER * torch.relu(w[:, 1:] - w[:, :1] + ORDER_MARGIN).sum(1).mean())
        opt.zero_grad()
        loss.backward()
        opt.step()
    w = w0.copy()
    w[sel] = torch.softmax(logit.detach(), 1).numpy()
    order = np.argsort(-w, axis=1, kind="stable")
    idx, w = np.take_along_axis(idx, order, 1), np.take_along_axis(w, order, 1)
    if not np.array_equal(segment_owner(idx, faces), owner):
        raise AssertionError("the weight refit moved a face to another segment")
    return idx, w / w.sum(1, keepdims=True)


def worst_volume_change(vertices, faces, joint_indices, joint_weights, rest_joints, R, X) -> np.ndarray:
    """(J,) worst |segment volume / rest − 1| over the poses, by linear blend skinning with these weights."""
    V = np.asarray(vertices, np.float64)
    owner = segment_owner(joint_indices, faces)
    t = X - np.einsum("tjab,jb->tja", R, rest_joints)
    posed = np.einsum("vk,tvka->tva", joint_weights,
                      np.einsum("tvkab,vb->tvka", R[:, joint_indices], V) + t[:, joint_indices])
    ref = segment_volumes(V, faces, owner, rest_joints)
    vol = np.array([segment_volumes(p, faces, owner, x) for p, x in zip(posed, X)])
    return np.abs(vol / np.where(ref == 0, 1, ref) - 1).max(0)
