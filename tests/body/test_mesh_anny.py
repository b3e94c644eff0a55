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

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def reference():
    pytest.importorskip("anny", reason="needs Anny (pip install -e '.[anny]'); its first model build takes minutes")
    trimesh = pytest.importorskip("trimesh", reason="needs trimesh (installed with Anny)")  # noqa: F841
    pytest.importorskip("rtree", reason="needs rtree for closest-point queries (pip install rtree)")
    sys.path.insert(0, str(REPO / "scripts"))
    import build_body_mesh as bm
    import build_skeleton_asset as sk

    anny_mod, model, regressor = sk.build_model()
    labels = list(model.bone_labels)
    body_idx, faces, W = bm.body_part(model)
    _, joints_t, G, verts_a = bm.body_rows(model, regressor, sk.neutral_phenotype(anny_mod, model), labels, body_idx)
    posed = bm.skin(verts_a, G, torch.tensor(W))[0] - joints_t[0, 0]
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
