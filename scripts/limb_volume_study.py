#!/usr/bin/env python
"""How much each limb segment of the open skinned body changes volume on the walk of the mesh test, and why
the upper arm is the exception (docs/export.md, "The open skinned body").

The measure (as tests/body/test_mesh.py's volume test): each face belongs to the joint that most of its
vertices are weighted on first; a segment's volume is the signed volume of the cones from its joint to its faces,
which a rigid motion of the segment leaves unchanged, so only skinning changes it. Figures are the worst frame's
|volume / reference - 1| on a 60-frame walk (knees to 63°, elbows to 46°, arms lowered ~70° from the T-pose).

Rows (needs Anny, ``pip install -e ".[anny]"``, as scripts/build_body_mesh.py):

* shipped asset: the decimated mesh, 4 weights, bound in the T-pose (what GLB, FBX, view and render use);
* Anny T-bind: the full mesh, Anny's weights summed per SMPL segment (4 largest), bound in the T-pose;
* Anny A-bind: the same weights bound in Anny's own rest pose (arms at ~45°): the T-pose rest and the walk posed
  from there, against the T-pose rest and against Anny's A-pose mesh;
* the T-pose rest itself against Anny's A-pose mesh (linear blend skinning from A to T already changes it).

Run: ``python scripts/limb_volume_study.py``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
sys.path.insert(0, str(REPO / "src"))

LIMBS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_shoulder",
         "right_shoulder", "left_elbow", "right_elbow")


def walk(T=60, fps=30.0):
    """The walk of tests/body/test_mesh.py (the same numbers)."""
    from htd_refine.bench.retarget import synthetic_walk_params
    from htd_refine.sequence import MotionSequence

    go, bp, tr = synthetic_walk_params(T, fps, np.random.default_rng(1))
    bp = bp.reshape(T, 21, 3).copy()
    t = np.arange(T) / fps
    bp[:, 3, 0] = 0.55 + 0.55 * np.sin(2 * np.pi * t)
    bp[:, 4, 0] = 0.55 - 0.55 * np.sin(2 * np.pi * t)
    bp[:, 17, 1] = -0.8 * (0.5 + 0.5 * np.sin(2 * np.pi * t))
    bp[:, 18, 1] = 0.8 * (0.5 + 0.5 * np.cos(2 * np.pi * t))
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    return MotionSequence(
        global_orient=go,
        body_pose=bp.reshape(T, 63),
        transl=tr,
        R_w2c=R,
        t_w2c=np.tile([0.0, 1.0, 5.0], (T, 1)),
        K=np.array([[800.0, 0, 480], [0, 800.0, 270], [0, 0, 1]]),
        fps=fps,
        family="smpl",
        image_size=(960, 540),
    )


def segment_volumes(v, faces, owner, centres):
    out = np.zeros(len(centres))
    p = v[faces] - centres[owner][:, None]
    np.add.at(out, owner, np.einsum("fi,fi->f", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6)
    return out


def top4(W):
    idx = np.argsort(-W, 1, kind="stable")[:, :4]
    w = np.take_along_axis(W, idx, 1)
    return idx, w / w.sum(1, keepdims=True)


def blend(C, idx, w, v):
    """Linear blend skinning: per-frame joint transforms C (T,J,4,4) of bind-pose vertices v (V,3)."""
    v1 = np.concatenate((v, np.ones((len(v), 1))), 1)
    out = np.zeros((C.shape[0], len(v), 3))
    for k in range(idx.shape[1]):
        out += w[:, k][None, :, None] * np.einsum("tvab,vb->tva", C[:, idx[:, k]], v1)[..., :3]
    return out


def worst(posed, joints, faces, owner, ref):
    vol = np.array([segment_volumes(posed[t], faces, owner, joints[t]) for t in range(len(posed))])
    return np.abs(vol / ref - 1).max(0)


def main() -> int:
    import torch

    torch.set_num_threads(1)
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.body.mesh import skin, skinned_mesh
    from htd_refine.conventions import SMPL_JOINT_NAMES

    try:
        import build_body_mesh as bm
        import build_skeleton_asset as sk

        anny_mod, model, regressor = sk.build_model()
    except ImportError as e:
        print(f"error: needs Anny (pip install -e '.[anny]'): {e}", file=sys.stderr)
        return 2
    body = SkeletonBody()
    out = pose_sequence(body, walk())
    R, X = out.rotmats.double().numpy(), out.joints.double().numpy()
    rest = body.rest_joints().double().numpy()
    rows = {}

    m = skinned_mesh(body)
    owner = np.array([np.bincount(f, minlength=24).argmax() for f in m.joint_indices[m.faces, 0]])
    rows["shipped asset (T-bind), vs T rest"] = worst(
        skin(m, R, X), X, m.faces, owner, segment_volumes(m.vertices, m.faces, owner, m.rest_joints)
    )

    labels = list(model.bone_labels)
    body_idx, faces, W = bm.body_part(model)
    _, jT, G, vA = bm.body_rows(model, regressor, sk.neutral_phenotype(anny_mod, model), labels, body_idx)
    G, jT, vA = G[0].numpy(), jT[0].numpy(), vA[0].numpy()
    shift = np.eye(4)
    shift[:3, 3] = rest[0] - jT[0]
    G = shift @ G  # Anny's A pose -> our T rest (model origin), per SMPL segment
    idx, w = top4(W)
    vT = blend(G[None], np.arange(24)[None].repeat(len(W), 0), W, vA)[0]  # the T rest: all of Anny's weights
    jA = np.einsum("jab,jb->ja", np.linalg.inv(G), np.concatenate((rest, np.ones((24, 1))), 1))[:, :3]
    owner = np.array([np.bincount(f, minlength=24).argmax() for f in idx[faces, 0]])
    M = np.tile(np.eye(4), (len(R), 24, 1, 1))  # T rest -> each frame
    M[:, :, :3, :3] = R
    M[:, :, :3, 3] = X - np.einsum("tjab,jb->tja", R, rest)
    ref_T = segment_volumes(vT, faces, owner, rest)
    ref_A = segment_volumes(vA, faces, owner, jA)
    rows["Anny T-bind (full mesh), vs T rest"] = worst(blend(M, idx, w, vT), X, faces, owner, ref_T)
    posed_A = blend(np.einsum("tjab,jbc->tjac", M, G), idx, w, vA)
    rows["Anny A-bind (full mesh), vs T rest"] = worst(posed_A, X, faces, owner, ref_T)
    rows["Anny A-bind (full mesh), vs A mesh"] = worst(posed_A, X, faces, owner, ref_A)
    rows["T rest itself vs A mesh"] = np.abs(ref_T / ref_A - 1)

    cols = [SMPL_JOINT_NAMES.index(n) for n in LIMBS]
    print(
        f"{'worst |volume change|':38s}"
        + "".join(f"{n.replace('left_', 'L ').replace('right_', 'R '):>12s}" for n in LIMBS)
    )
    for name, v in rows.items():
        print(f"{name:38s}" + "".join(f"{100 * v[j]:11.1f}%" for j in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
