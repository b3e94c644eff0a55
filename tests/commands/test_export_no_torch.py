"""`export --to glb|bvh` never imports torch (its start-up was most of the export's time), and the torch-free
open body gives the same file as the torch body model (to float32 rounding)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from htd_refine.bench.retarget import synthetic_walk_params
from htd_refine.body.mesh import open_rest_joints, open_skinned_mesh, skinned_mesh
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.io.npz import save_sequence_npz
from htd_refine.io.writers.gltf import accessor, export_glb, read_glb
from htd_refine.sequence import MotionSequence

SRC = Path(__file__).resolve().parents[2] / "src"


def _walk(T=40, family="smplx", betas=None):
    go, bp, tr = synthetic_walk_params(T, 30.0, np.random.default_rng(3))
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    C = np.stack((tr[:, 0], np.full(T, 1.5), tr[:, 2] + 4.0), 1)
    return MotionSequence(global_orient=go, body_pose=bp, transl=tr, R_w2c=R, t_w2c=-np.einsum("tij,tj->ti", R, C),
                          K=np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]), fps=30.0, family=family,
                          image_size=(1280, 720), betas=betas)


@pytest.mark.parametrize("to", ["glb", "bvh"])
def test_export_does_not_import_torch(tmp_path, to):
    npz = tmp_path / "walk.npz"
    save_sequence_npz(npz, _walk())
    out = tmp_path / f"walk.{to}"
    code = ("import sys\nfrom htd_refine.cli import main\n"
            f"rc = main(['export', {str(npz)!r}, '-o', {str(out)!r}])\n"
            "print('RC', rc, 'TORCH', 'torch' in sys.modules, 'SCIPY', 'scipy' in sys.modules)\n")
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "HOME": str(tmp_path)},
    )
    assert "RC 0" in r.stdout, r.stdout + r.stderr
    assert "TORCH False" in r.stdout, f"export --to {to} imported torch"
    if to == "glb":
        assert "SCIPY False" in r.stdout, "export --to glb imported scipy (about a second of start-up)"
    assert out.stat().st_size > 1000


@pytest.mark.parametrize("family", ["smpl", "smplh", "smplx", "none"])
def test_open_rest_joints_equal_the_skeleton_body(family):
    body = SkeletonBody(family)
    b = np.linspace(-1.5, 2.0, body.num_betas)
    import torch

    for betas in (None, b, b[:3]):
        ref = body.rest_joints(None if betas is None else torch.as_tensor(betas, dtype=body.dtype)).double().numpy()
        assert np.abs(open_rest_joints(family, betas) - ref).max() < 1e-6
    m0, m1 = open_skinned_mesh(family, b), skinned_mesh(body, b)
    assert np.abs(m0.vertices - m1.vertices).max() < 1e-6 and np.abs(m0.rest_joints - m1.rest_joints).max() < 1e-6
    assert np.array_equal(m0.faces, m1.faces) and np.array_equal(m0.joint_indices, m1.joint_indices)
    # betas of another model (more coefficients than the open body's) are ignored by both
    assert np.abs(open_rest_joints(family, np.ones(10)) - open_rest_joints(family)).max() == 0


@pytest.mark.parametrize("betas", [None, np.array([[1.0, -0.5, 0.3, 0.0, 0.2, -1.0]])])
def test_glb_unchanged_against_the_torch_body(tmp_path, betas):
    seq = _walk(betas=betas)
    a, b = tmp_path / "numpy.glb", tmp_path / "torch.glb"
    export_glb(a, seq)  # default: the open body without torch
    export_glb(b, seq, body=SkeletonBody(seq.family))  # the torch body model, as before
    (da, ba), (db, bb) = read_glb(a), read_glb(b)
    assert [x["count"] for x in da["accessors"]] == [x["count"] for x in db["accessors"]]
    assert [n["name"] for n in da["nodes"]] == [n["name"] for n in db["nodes"]]
    for i in range(len(da["accessors"])):
        x, y = accessor(da, ba, i).astype(np.float64), accessor(db, bb, i).astype(np.float64)
        assert np.abs(x - y).max() < 1e-6, f"accessor {i}"
    for na, nb in zip(da["nodes"], db["nodes"]):
        if "translation" in na:
            assert np.abs(np.subtract(na["translation"], nb["translation"])).max() < 1e-6
