#!/usr/bin/env python
"""How much each limb segment of the open skinned body changes volume on the walk and the arms-down sweep of
the mesh tests, before and after the shoulder weight refit (docs/export.md, "The open skinned body").

The measure (as tests/body/test_mesh.py's volume test): each face belongs to the joint that most of its
vertices are weighted on first; a segment's volume is the signed volume of the cones from its joint to its faces,
which a rigid motion of the segment leaves unchanged, so only skinning changes it. Figures are the worst frame's
|volume / reference - 1| on the tests' 60-frame walk (knees to 63°, elbows to 46°, arms lowered ~70° from the
T-pose) and 24-frame arms-down sweep (arms lowered to 80° swinging ±23°, elbows bent 29°). Neither motion is
among the arm sweeps the refit is fitted on (scripts/body_mesh_weights.py).

Rows (needs Anny, ``pip install -e ".[anny]"``, as scripts/build_body_mesh.py):

* shipped asset: the decimated mesh, 4 weights refitted around the shoulders, bound in the T-pose (what GLB, FBX,
  view and render use);
* before the refit: the same mesh with Anny's weights summed per SMPL segment (4 largest), as build step 5 gives;
* Anny T-bind: the full mesh, Anny's weights summed per SMPL segment (4 largest), bound in the T-pose;
* Anny A-bind: the same weights bound in Anny's own rest pose (arms at ~45°): the T-pose rest and the motion posed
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

sys.path.insert(0, str(REPO))

LIMBS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_shoulder",
         "right_shoulder", "left_elbow", "right_elbow")
TORSO = ("left_collar", "right_collar", "spine3", "spine2")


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


def anny_reference(rest):
    """Anny's neutral adult: (A→T transforms per SMPL segment (24,4,4) in our model frame, dense weights (V,24),
    A-pose vertices (V,3), faces, A-pose joints (24,3)), or None without Anny."""
    try:
        import build_body_mesh as bm
        import build_skeleton_asset as sk

        anny_mod, model, regressor = sk.build_model()
    except ImportError as e:
        print(f"error: needs Anny (pip install -e '.[anny]'): {e}", file=sys.stderr)
        return None
    body_idx, faces, W = bm.body_part(model)
    _, jT, G, vA = bm.body_rows(model, regressor, sk.neutral_phenotype(anny_mod, model), list(model.bone_labels),
                                body_idx)
    G, jT, vA = G[0].numpy(), jT[0].numpy(), vA[0].numpy()
    shift = np.eye(4)
    shift[:3, 3] = rest[0] - jT[0]
    G = shift @ G  # Anny's A pose -> our T rest (model origin), per SMPL segment
    jA = np.einsum("jab,jb->ja", np.linalg.inv(G), np.concatenate((rest, np.ones((24, 1))), 1))[:, :3]
    return G, W, vA, faces, jA


def unrefitted_weights(m, vT, faces, W):
    """The shipped mesh's weights before the refit (build step 5): Anny's summed weights at the closest point of the
    full T-posed mesh (barycentric), 4 largest."""
    import trimesh

    full = trimesh.Trimesh(vT, faces, process=False)
    closest, _, tri = trimesh.proximity.closest_point(full, m.vertices)
    bary = trimesh.triangles.points_to_barycentric(full.triangles[tri], closest)
    return top4(np.einsum("nk,nkj->nj", bary, W[faces[tri]]))


def motion_rows(m, ref, R, X, rest):
    """{row name: (J,) worst |volume change|} for one motion (R, X)."""
    from htd_refine.body.mesh import SkinnedMesh, skin

    G, W, vA, faces, jA, vT, pre = ref
    rows = {}
    owner = np.array([np.bincount(f, minlength=24).argmax() for f in m.joint_indices[m.faces, 0]])
    ref_m = segment_volumes(m.vertices, m.faces, owner, m.rest_joints)
    rows["shipped asset (refitted, T-bind)"] = worst(skin(m, R, X), X, m.faces, owner, ref_m)
    m0 = SkinnedMesh(m.vertices, m.faces, pre[0], pre[1], m.rest_joints, m.parents)
    owner0 = np.array([np.bincount(f, minlength=24).argmax() for f in pre[0][m.faces, 0]])
    rows["same mesh before the refit"] = worst(skin(m0, R, X), X, m.faces, owner0,
                                               segment_volumes(m.vertices, m.faces, owner0, m.rest_joints))
    idx, w = top4(W)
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
    return rows


def surface_cost(m, pre, R, X) -> str:
    """What the refit costs the surface on one motion: edge stretch (posed / rest length) of both weightings and
    how far apart their posed vertices are."""
    from htd_refine.body.mesh import SkinnedMesh, skin

    e = np.unique(np.sort(np.concatenate((m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]])), 1), axis=0)
    l0 = np.linalg.norm(m.vertices[e[:, 0]] - m.vertices[e[:, 1]], axis=1)
    posed = {"refitted": skin(m, R, X),
             "before": skin(SkinnedMesh(m.vertices, m.faces, pre[0], pre[1], m.rest_joints, m.parents), R, X)}
    parts = []
    for name, p in posed.items():
        st = np.linalg.norm(p[:, e[:, 0]] - p[:, e[:, 1]], axis=-1) / l0
        parts.append(f"{name}: edge stretch {st.min():.2f}-{st.max():.2f}, p99.9 |log| "
                     f"{np.percentile(np.abs(np.log(st)), 99.9):.2f}")
    d = np.linalg.norm(posed["refitted"] - posed["before"], axis=-1)
    return "; ".join(parts) + f"; vertices apart max {d.max() * 1000:.0f} mm, p99 {np.percentile(d, 99) * 1000:.0f} mm"


def main() -> int:
    import torch

    torch.set_num_threads(1)
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.body.mesh import skinned_mesh
    from htd_refine.conventions import SMPL_JOINT_NAMES
    from tests.body.test_mesh import _arms_down, _walk

    body = SkeletonBody()
    rest = body.rest_joints().double().numpy()
    anny = anny_reference(rest)
    if anny is None:
        return 2
    G, W, vA, faces, jA = anny
    vT = blend(G[None], np.arange(24)[None].repeat(len(W), 0), W, vA)[0]  # the T rest: all of Anny's weights
    m = skinned_mesh(body)
    ref = (G, W, vA, faces, jA, vT, unrefitted_weights(m, vT, faces, W))
    names = LIMBS + TORSO
    cols = [SMPL_JOINT_NAMES.index(n) for n in names]
    for label, motion in (("walk", _walk), ("arms down", _arms_down)):
        out = pose_sequence(body, motion())
        R, X = out.rotmats.double().numpy(), out.joints.double().numpy()
        rows = motion_rows(m, ref, R, X, rest)
        print(f"{'worst |volume change|, ' + label:38s}"
              + "".join(f"{n.replace('left_', 'L ').replace('right_', 'R '):>11s}" for n in names))
        for name, v in rows.items():
            print(f"{name:38s}" + "".join(f"{100 * v[j]:10.1f}%" for j in cols))
        print("  surface, " + surface_cost(m, ref[-1], R, X))
    return 0


if __name__ == "__main__":
    sys.exit(main())
