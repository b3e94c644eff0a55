"""The shipped skinned body against Anny itself (skips without Anny: pip install -e ".[anny]" plus trimesh and rtree).

Anny's full mesh of the neutral adult, posed from its A-pose into the skeleton's T-pose with all of Anny's
weights by the rotations of scripts/build_skeleton_asset.py, is the reference: every shipped vertex lies on it
to 1 mm, and the shipped rest joints are the skeleton asset's.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference():
    pytest.importorskip("anny", reason="needs Anny (pip install -e '.[anny]'); its first model build takes minutes")
    trimesh = pytest.importorskip("trimesh", reason="needs trimesh (installed with Anny)")
    pytest.importorskip("rtree", reason="needs rtree for closest-point queries (pip install rtree)")
    sys.path.insert(0, str(REPO / "scripts"))
    import build_body_mesh as bm
    import build_skeleton_asset as sk

    anny_mod, model, regressor = sk.build_model()
    labels = list(model.bone_labels)
    faces_all = model.faces.numpy()
    full = trimesh.Trimesh(model.template_vertices.numpy(), faces_all, process=False)
    comps = trimesh.graph.connected_components(full.edges, nodes=np.arange(len(full.vertices)))
    body_idx = np.sort(max(comps, key=len))
    remap = -np.ones(len(full.vertices), int)
    remap[body_idx] = np.arange(len(body_idx))
    faces = remap[faces_all[np.isin(faces_all, body_idx).all(1)]]
    seg = bm.bone_segments(labels, list(model.bone_parents))
    bi = model.vertex_bone_indices.numpy()[body_idx]
    bw = model.vertex_bone_weights.numpy()[body_idx]
    W = np.zeros((len(body_idx), 24))
    np.add.at(W, (np.repeat(np.arange(len(body_idx)), bi.shape[1]), seg[bi].ravel()), bw.ravel())
    _, joints_t, G, verts_a = bm.body_rows(model, regressor, sk.neutral_phenotype(anny_mod, model), labels, body_idx)
    posed = bm.skin(verts_a, G, torch.tensor(W / W.sum(1, keepdims=True)))[0] - joints_t[0, 0]
    return trimesh.Trimesh(posed.numpy(), faces, process=False), (joints_t[0] - joints_t[0, 0]).numpy()


def test_shipped_mesh_lies_on_annys_t_posed_mesh(reference):
    import trimesh

    from htd_refine.body.mesh import load_mesh_asset
    from htd_refine.body.skeleton import load_asset

    ref, joints = reference
    v = load_mesh_asset()["vertices"].astype(np.float64)
    _, dist, _ = trimesh.proximity.closest_point(ref, v)
    assert dist.max() < 1e-3, f"a shipped vertex is {dist.max() * 1000:.2f} mm off Anny's T-posed surface"
    assert np.abs(np.asarray(load_asset()["joints_rest"]) - joints).max() < 1e-4
