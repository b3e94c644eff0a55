"""The command line end to end: help, refine on the generic npz, errors, demo, inspect, export."""
import json

import numpy as np
import pytest

from htd_refine.cli import COMMANDS, main


def _walk_npz(path, T=60, with_kp=True):
    """A generic-npz input made by the body itself (skeleton, smplx convention) with a static camera."""
    import torch

    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.body import SkeletonBody
    from htd_refine.conventions import project, world_to_camera

    rng = np.random.default_rng(0)
    body = SkeletonBody("smplx")
    gt = gt_from_params(body, *synthetic_walk_params(T, 30.0, rng), fps=30.0)
    R = np.tile(np.eye(3), (T, 1, 1))
    R[:, 1, 1] = R[:, 2, 2] = -1  # a camera looking along -z, y down: world y-up → camera y-down
    centre = np.array([0.0, 1.2, 6.0])
    t = -np.einsum("tij,j->ti", R, centre)
    K = np.array([[1500.0, 0, 960], [0, 1500, 540], [0, 0, 1]])
    fields = dict(global_orient=gt.global_orient + rng.normal(0, 0.02, (T, 3)), body_pose=gt.body_pose,
                  transl=gt.transl + rng.normal(0, 0.01, (T, 3)), R_w2c=R, t_w2c=t, K=K, fps=30.0, family="smplx",
                  image_size=np.array([1920, 1080]))
    if with_kp:
        cam = world_to_camera(torch.as_tensor(gt.coco17), torch.as_tensor(R), torch.as_tensor(t))
        fields["kp2d"] = project(cam, torch.as_tensor(K)).numpy()
        fields["kp2d_conf"] = np.ones((T, 17))
    np.savez(path, **fields)
    return gt


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for name, _, _ in COMMANDS:
        assert name in out


def test_refine_npz_writes_fields_and_report(tmp_path):
    src = tmp_path / "in.npz"
    _walk_npz(src)
    out, rep = tmp_path / "out.npz", tmp_path / "rep.json"
    assert (
        main(["refine", str(src), "-o", str(out), "--solver", "adam", "--iters", "40", "--report", str(rep), "--quiet"])
        == 0
    )
    with np.load(out) as z:
        for key in (
            "global_orient",
            "body_pose",
            "transl",
            "R_w2c",
            "t_w2c",
            "K",
            "fps",
            "joints_world",
            "coco17_world",
            "feet_world",
        ):
            assert key in z.files, key
        assert z["joints_world"].shape == (60, 24, 3) and np.isfinite(z["joints_world"]).all()
    report = json.loads(rep.read_text())
    assert report["iters"] == 40 and report["cues"] in ("pva", "kp2d")


def test_refine_iters0_no_postproc_is_the_initialization(tmp_path):
    src = tmp_path / "in.npz"
    _walk_npz(src)
    out = tmp_path / "out.npz"
    assert main(["refine", str(src), "-o", str(out), "--iters", "0", "--no-postproc", "--cues", "none", "--quiet"]) == 0
    with np.load(src) as a, np.load(out) as b:
        np.testing.assert_allclose(b["transl"], a["transl"], atol=1e-6)
        np.testing.assert_allclose(b["body_pose"], a["body_pose"], atol=1e-6)


def test_bad_input_names_file_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, global_orient=np.zeros((10, 3)), transl=np.zeros((10, 3)))
    out = tmp_path / "never.npz"
    assert main(["refine", str(bad), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.npz" in err and "body_pose" in err
    assert not out.exists()  # no half-written output


def test_inspect_and_export_bvh(tmp_path, capsys):
    src = tmp_path / "in.npz"
    _walk_npz(src)
    assert main(["inspect", str(src)]) == 0
    assert "frames: 60" in capsys.readouterr().out
    bvh = tmp_path / "out.bvh"
    assert main(["export", str(src), "--to", "bvh", "-o", str(bvh)]) == 0
    assert bvh.read_text().startswith("HIERARCHY")


def test_demo_runs_and_improves_jitter(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "90", "--iters", "150", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    assert m["HTD-Refine"]["jitter"] < 0.5 * m["init"]["jitter"]
    for f in ("refined.npz", "init.npz", "gt.npz", "cues.npz", "dynamics.png"):
        assert (out / f).is_file(), f
