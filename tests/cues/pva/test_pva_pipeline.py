"""PVA-Net data, training, prediction and evaluation (fast; no ../shared data needed)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from htd_refine.bench.cues_sim import simulate_kp2d
from htd_refine.bench.pva_data import FilmBank, WindowConfig, film_clip, synthesize_window
from htd_refine.bench.retarget import CORRESPONDENCE, gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import SMPL_PARENTS
from htd_refine.cues.boxes import bbox_from_keypoints
from htd_refine.mocap.bvh import CMU_UNIT_TO_M, write_bvh

FPS = 30.0


@pytest.fixture(scope="module")
def body():
    return SkeletonBody(family="smplx")


@pytest.fixture(scope="module")
def gt(body):
    return gt_from_params(body, *synthetic_walk_params(80, FPS, np.random.default_rng(0)), fps=FPS)


# ------------------------------------------------------------------------------- windows
def test_window_targets_are_camera_finite_differences(gt):
    w = synthesize_window(gt, np.random.default_rng(1), WindowConfig(window=64))
    L = 64
    assert w["kp_feat"].shape == (L, 17, 4) and w["kp_conf"].shape == (L, 17)
    assert w["kp2d"].shape == (L, 17, 2) and w["vel"].shape == (L, 17, 3) and w["acc"].shape == (L, 17, 3)
    assert w["valid"].all()
    jc = w["joints_cam"].astype(np.float64)
    np.testing.assert_allclose(w["vel"][1:], (jc[1:] - jc[:-1]) * FPS, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(w["acc"][1:-1], (jc[2:] - 2 * jc[1:-1] + jc[:-2]) * FPS**2, rtol=1e-4, atol=5e-2)
    assert np.isnan(w["vel"][0]).all() and np.isnan(w["acc"][[0, -1]]).all()
    # kp2d target: the GT projection in the box-normalized coordinates of the input features
    uv = np.einsum("tij,tnj->tni", w["K"], jc / jc[..., 2:3])[..., :2]
    back = w["kp2d"] * w["bbox_scale"][:, None, None] + w["bbox_center"][:, None]
    np.testing.assert_allclose(back, uv, atol=1e-2)
    feat_box = (w["kp_px"] - w["bbox_center"][:, None]) / w["bbox_scale"][:, None, None]
    np.testing.assert_allclose(w["kp_feat"][..., :2], feat_box, atol=1e-5)


def test_window_padding_and_determinism(gt):
    w = synthesize_window(gt, np.random.default_rng(2), WindowConfig(window=100))
    assert w["valid"].sum() == 80 and not w["valid"][80:].any()
    assert np.isnan(w["vel"][80:]).all()
    bank = lambda: FilmBank([gt], 3, seed=5, cfg=WindowConfig(window=32), films=1, progress=False)  # noqa: E731
    a, b, c = bank().batch(7), bank().batch(7), bank().batch(8)
    assert a["init_feat"].shape == (3, 32, 17, 13)
    for k in a:
        assert torch.equal(torch.nan_to_num(a[k].float()), torch.nan_to_num(b[k].float())), k
    assert not torch.equal(a["kp_feat"], c["kp_feat"])


def test_bbox_from_keypoints_ignores_low_confidence():
    kp = np.zeros((5, 17, 2), np.float32)
    kp[:, :, 0] = np.linspace(100, 200, 17)
    kp[:, :, 1] = np.linspace(300, 500, 17)
    conf = np.ones((5, 17), np.float32)
    kp[:, 0] = 5000.0
    conf[:, 0] = 0.0  # a wild low-confidence point must not stretch the box
    c, s = bbox_from_keypoints(kp, conf, smooth_s=0)
    assert c.shape == (5, 2) and s.shape == (5,)
    assert s[0] == pytest.approx(1.2 * (500 - 300 * 1 - (500 - 300) / 16 * 1), rel=0.05)
    assert 100 < c[0, 0] < 200


def test_init_stream_is_the_simulated_hmr_in_camera_space(gt):
    f = film_clip(gt, np.random.default_rng(3), WindowConfig(augment=False), kind="static")
    T = gt.num_frames
    assert f["init_cam"].shape == (T, 17, 3) and f["init_feat"].shape == (T, 17, 13)
    err = np.linalg.norm(f["init_cam"] - f["joints_cam"], axis=-1).mean()
    assert 0.005 < err < 0.5, err  # an HMR-like error: present, but centimetres, not metres
    assert f["init_model"] in ("tram", "gvhmr", "human3r")
    # the velocity feature is the init's own backward difference (scaled)
    from htd_refine.cues.features import VEL_SCALE

    v = (f["init_cam"][1:] - f["init_cam"][:-1]) * FPS * VEL_SCALE
    np.testing.assert_allclose(f["init_feat"][1:, :, 3:6], v, atol=1e-3)


def test_cues_layer_never_imports_bench():
    """cues/ sits below bench/ (layout rule): importing every cues module must not load bench."""
    import pathlib
    import subprocess
    import sys

    import htd_refine.cues as pkg

    root = pathlib.Path(pkg.__file__).parent
    mods = sorted("htd_refine.cues." + ".".join(p.relative_to(root).with_suffix("").parts)
                  for p in root.rglob("*.py") if p.name != "__init__.py")
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "bad = sorted(m for m in sys.modules if m.startswith('htd_refine.bench'))\n"
            + "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    for p in root.rglob("*.py"):
        assert "from ..bench" not in p.read_text() and "from ...bench" not in p.read_text(), p


# ------------------------------------------------------------------ synthetic mocap folder
def _write_cmu_bvh(path, body, T, seed):
    """A CMU-named BVH (tag 'cmu' from the folder name) walking like :func:`synthetic_walk_params`."""
    from scipy.spatial.transform import Rotation

    corr = CORRESPONDENCE["cmu"]
    smpl = sorted(corr)
    names = [corr[j][0] for j in smpl]

    def anc(j):  # nearest ancestor that is in the subset
        p = SMPL_PARENTS[j]
        while p >= 0 and p not in corr:
            p = SMPL_PARENTS[p]
        return p

    parents = np.array([-1 if anc(j) < 0 else smpl.index(anc(j)) for j in smpl])
    rest = body.rest_joints().detach().double().numpy()
    offsets = np.array([rest[j] - (rest[anc(j)] if anc(j) >= 0 else 0) for j in smpl]) / CMU_UNIT_TO_M
    go, pose, transl = synthetic_walk_params(T, FPS, np.random.default_rng(seed))
    rot = np.tile(np.eye(3), (T, len(smpl), 1, 1))
    rot[:, 0] = Rotation.from_rotvec(go).as_matrix()
    pose = pose.reshape(T, 21, 3)
    for j in (1, 2, 4, 5):  # hips and knees: same parent in both trees
        rot[:, smpl.index(j)] = Rotation.from_rotvec(pose[:, j - 1]).as_matrix()
    root = (transl + rest[0] + np.array([0, 0.9, 0])) / CMU_UNIT_TO_M
    write_bvh(path, names, parents, offsets, root, rot, FPS)


@pytest.fixture(scope="module")
def mocap(tmp_path_factory, body):
    root = tmp_path_factory.mktemp("mocap")
    for sub, seeds in (("cmu_train", (1, 2)), ("cmu_131_bvh", (3,))):
        (root / sub).mkdir()
        for s in seeds:
            _write_cmu_bvh(root / sub / f"walk_{s}.bvh", body, 70, s)
    return root


COMMON = ["--ik-iters", "12", "--threads", "1", "--quiet"]
TINY = ["--batch", "2", "--window", "24", "--width", "32", "--heads", "1", "--blocks", "1",
        "--stats-windows", "8", "--ckpt-every", "2", "--seed", "3"]


def _train(mocap, out, *extra):
    from htd_refine.cli import main

    cache = str(mocap.parent / "cache")
    return main(["train-pva", "--mocap", str(mocap), "--out", str(out), "--cache-dir", cache, *COMMON, *TINY, *extra])


@pytest.fixture(scope="module")
def trained(mocap, tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    assert _train(mocap, d / "full.pt", "--steps", "4", "--films", "1") == 0
    return d


@pytest.fixture(scope="module")
def trained_kp(mocap, tmp_path_factory):
    d = tmp_path_factory.mktemp("run_kp")
    assert _train(mocap, d / "kp.pt", "--steps", "2", "--films", "1", "--stream", "keypoints") == 0
    return d


def test_train_writes_model_with_provenance(trained):
    from htd_refine.cues.pva import load_model

    model, extra = load_model(trained / "full.pt")
    assert extra["steps"] == 4 and extra["seed"] == 3 and extra["window"] == 24
    assert extra["train_subsets"] == ["cmu_train"] and extra["val_subsets"] == ["cmu_131_bvh"]
    lo, hi = extra["vel_range"]
    assert lo < 0 < hi and extra["acc_range"][1] > extra["acc_range"][0]
    assert "train-pva" in extra["train_command"]
    assert (trained / "full.ckpt.pt").exists()
    assert float(model.stats.vel_std.min()) > 0


def test_resume_continues_exactly(mocap, trained):
    d = trained
    assert _train(mocap, d / "part.pt", "--steps", "4", "--films", "1", "--stop-after", "2") == 0
    assert not (d / "part.pt").exists()
    ck = torch.load(d / "part.ckpt.pt", weights_only=True)
    assert ck["step"] == 2
    assert _train(mocap, d / "part.pt", "--steps", "4", "--films", "1", "--resume", str(d / "part.ckpt.pt")) == 0
    a = torch.load(d / "full.pt", weights_only=True)["state_dict"]
    b = torch.load(d / "part.pt", weights_only=True)["state_dict"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert torch.load(d / "part.ckpt.pt", weights_only=True)["step"] == 4


def test_predict_cues_shapes_and_units(trained, gt):
    from htd_refine.cues.predict import predict_cues

    T = gt.num_frames
    rng = np.random.default_rng(4)
    pelvis = 0.5 * (gt.coco17[:, 11] + gt.coco17[:, 12])
    sc = make_scene("moving", pelvis, gt.coco17, FPS, rng)
    kp, conf, _ = simulate_kp2d(gt.coco17, sc.R_w2c, sc.t_w2c, sc.K, sc.image_size, FPS, rng)
    seq = gt.to_sequence(sc.R_w2c, sc.t_w2c, sc.K, image_size=sc.image_size)
    seq = seq.replace(kp2d=kp, kp2d_conf=conf)
    cues = predict_cues(seq, model_path=trained / "full.pt")
    assert cues.kp2d.shape == (T, 17, 2) and cues.kp2d_conf.shape == (T, 17)
    assert cues.vel.shape == (T, 17, 3) and cues.acc.shape == (T, 17, 3) and cues.fps == FPS
    assert np.isfinite(cues.kp2d).all() and np.isfinite(cues.vel).all()
    assert (cues.vel[0] == 0).all() and (cues.acc[[0, -1]] == 0).all()
    assert cues.meta["window"] == 24 and len(cues.meta["vel_range"]) == 2
    # refined keypoints are pixels near the detections, velocities m/s of a walk
    assert np.median(np.linalg.norm(cues.kp2d - kp, axis=-1)) < 200
    assert np.abs(cues.vel).max() < 50
    from htd_refine.cues.predict import init_joints_from_sequence, predict_from_keypoints

    assert cues.meta["init_stream"] and not cues.meta["resampled"]
    init = init_joints_from_sequence(seq)
    raw = predict_from_keypoints(kp, conf, sc.K, FPS, model_path=trained / "full.pt", use_kp_head=False,
                                 init_joints_cam=init)
    np.testing.assert_array_equal(raw.kp2d, kp)
    np.testing.assert_allclose(raw.vel, cues.vel)
    assert raw.meta["kp2d_from"] == "input detections"


def test_predict_without_weights_is_a_clear_error(monkeypatch, tmp_path, gt):
    from htd_refine.cues import predict

    monkeypatch.setattr(predict, "shipped_model_path", lambda: tmp_path / "none.pt")
    seq = gt.to_sequence(np.tile(np.eye(3), (gt.num_frames, 1, 1)), np.tile([0, 0, 5.0], (gt.num_frames, 1)),
                         np.array([[1000, 0, 500], [0, 1000, 500], [0, 0, 1.0]]))
    seq = seq.replace(kp2d=np.zeros((gt.num_frames, 17, 2), np.float32))
    with pytest.raises(FileNotFoundError, match="no PVA-Net weights"):
        predict.predict_cues(seq)


def test_eval_pva_json(mocap, trained, tmp_path):
    from htd_refine.cli import main

    out = tmp_path / "eval.json"
    rc = main(["eval-pva", "--mocap", str(mocap), "--model", str(trained / "full.pt"), "--json", str(out),
               "--repeats", "1", "--cache-dir", str(mocap.parent / "cache"), *COMMON])
    assert rc == 0
    res = json.loads(out.read_text())
    for k in ("velocity", "acceleration"):
        assert set(res[k]) == {"pce@0.10", "pce@0.05", "pce@0.01"}
        assert all(0 <= v <= 100 for v in res[k].values())
    for k in ("pck@10", "pck@5", "accel_2d"):
        assert k in res and k in res["input"]
    assert set(res["by_scene"]) == {"static", "moving"}


def test_predict_pva_cli(tmp_path, trained, trained_kp, gt, capsys):
    from htd_refine.cli import main
    from htd_refine.cues.cues import load_cues_npz
    from htd_refine.io.npz import save_sequence_npz

    T = gt.num_frames
    K = np.array([[1500, 0, 960], [0, 1500, 540], [0, 0, 1.0]])
    seq = gt.to_sequence(np.tile(np.eye(3), (T, 1, 1)), np.tile([0, 0, 5.0], (T, 1)), K)
    nokp = tmp_path / "nokp.npz"
    save_sequence_npz(nokp, seq)
    rc = main(["predict-pva", str(nokp), "-o", str(tmp_path / "c.npz"), "--model", str(trained / "full.pt")])
    assert rc == 2
    assert "no 2D keypoints" in capsys.readouterr().err
    # a plain keypoints file: kp2d (T,17,3) [x, y, conf], K, fps
    cam = np.asarray(gt.coco17) + np.array([0, -1.0, 5.0])
    uv = cam[..., :2] / cam[..., 2:3] * 1500 + np.array([960, 540])
    kpf = tmp_path / "kp.npz"
    np.savez(kpf, kp2d=np.concatenate([uv, np.full((T, 17, 1), 0.9)], -1), K=K, fps=FPS)
    rc = main(["predict-pva", str(kpf), "-o", str(tmp_path / "c.npz"), "--model", str(trained / "full.pt")])
    assert rc == 2  # a model with the init stream needs the whole HMR sequence, not keypoints alone
    assert "initialization" in capsys.readouterr().err
    rc = main(["predict-pva", str(kpf), "-o", str(tmp_path / "c.npz"), "--model", str(trained_kp / "kp.pt")])
    assert rc == 0
    c = load_cues_npz(tmp_path / "c.npz")
    assert c.vel.shape == (T, 17, 3) and c.fps == FPS
