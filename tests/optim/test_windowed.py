"""Offline refinement in windows (``optim.windowed``, ``refine --window``): the plan, agreement with the
whole-sequence solve, seams, the camera, the memory check before ``--window off``."""
import json

import numpy as np
import pytest

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.cli import main
from htd_refine.core.errors import InputError
from htd_refine.metrics.motion import jitter
from htd_refine.optim import CameraConfig, RefineConfig, ScaleConfig, SolverConfig, refine
from htd_refine.optim.camera import FROM_ROOTS, smooth_camera
from htd_refine.optim.windowed import (
    AUTO_MAX_WHOLE,
    DEFAULT_WINDOW,
    check_fits,
    estimate_whole_bytes,
    parse_window,
    plan_windows,
    refine_windowed,
    window_size,
)
from tests.helpers.walks import exact_cues, make_walk, shaky_walk, world_coco


def test_plan_partitions_the_frames():
    for T, n in ((1000, 100), (1049, 100), (1050, 100), (95, 100), (3001, 1000)):
        p = plan_windows(T, n, lookahead=20, context=8)
        assert p.commit[0] == 0 and p.commit_end[-1] == T
        assert all(e == t2 for e, t2 in zip(p.commit_end[:-1], p.commit[1:]))  # consecutive, no gap, no overlap
        assert all(e - t >= min(T, n // 2) for t, e in zip(p.commit, p.commit_end))
        assert all(e - t < n + n // 2 for t, e in zip(p.commit, p.commit_end))
        assert p.start == [max(0, t - 8) for t in p.commit]
        assert p.stop == [min(T, e + 20) for e in p.commit_end]
    assert len(plan_windows(1049, 100)) == 10 and len(plan_windows(1050, 100)) == 11


def test_window_setting():
    assert parse_window("AUTO") == "auto" and parse_window("off") == "off" and parse_window("400") == 400
    for bad in ("sometimes", "10", "-5", "1.5"):
        with pytest.raises(ValueError):
            parse_window(bad)
    assert window_size(AUTO_MAX_WHOLE, "auto") is None
    assert window_size(AUTO_MAX_WHOLE + 1, "auto") == DEFAULT_WINDOW
    assert window_size(10 ** 6, "off") is None
    assert window_size(150, 100) is None and window_size(151, 100) == 100


@pytest.fixture(scope="module")
def walk360():
    body = SkeletonBody("smpl")
    clean = make_walk(360)
    noisy = make_walk(360, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, clean)
    cfg = RefineConfig(progress=False)
    whole = refine(noisy, body, cues, cfg)
    win = refine_windowed(noisy, body, cues, cfg, window=100, lookahead=30)
    return body, clean, noisy, cues, whole, win


def _err(body, seq, clean):
    return float(np.linalg.norm(world_coco(body, seq) - world_coco(body, clean), axis=-1).mean())


def test_windowed_agrees_with_the_whole_sequence_solve(walk360):
    body, clean, noisy, cues, whole, win = walk360
    assert win.solver["windows"] == 4 and [w["commit"] for w in win.solver["per_window"]][0] == [0, 100]
    for k in ("global_orient", "body_pose", "transl"):
        assert np.isfinite(getattr(win.sequence, k)).all()
    e_init, e_whole, e_win = (_err(body, s, clean) for s in (noisy, whole.sequence, win.sequence))
    assert e_win < 0.6 * e_init  # it refines ...
    assert abs(e_win - e_whole) / e_whole < 0.02  # ... as the whole-sequence solve does
    d = np.abs(world_coco(body, win.sequence) - world_coco(body, whole.sequence)).max()
    assert d < 0.01  # every joint of every frame within 1 cm of the whole-sequence solution
    np.testing.assert_array_equal(win.sequence.t_w2c, noisy.t_w2c)  # a given camera: untouched
    np.testing.assert_array_equal(win.sequence.R_w2c, noisy.R_w2c)


def test_seams_add_no_jitter(walk360):
    body, clean, noisy, cues, whole, win = walk360
    seams = [w["commit"][0] for w in win.solver["per_window"]][1:]
    jw = jitter(world_coco(body, win.sequence), 30.0, per_frame=True)
    jo = jitter(world_coco(body, whole.sequence), 30.0, per_frame=True)
    mask = np.zeros(len(jw), bool)
    for s in seams:
        mask[s - 3:s] = True
    # the seam samples of the windowed output are as smooth as the whole solve's at the same frames
    assert jw[mask].mean() / jo[mask].mean() < 1.05


def test_one_piece_is_refine_bit_for_bit():
    body = SkeletonBody("smpl")
    noisy = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, make_walk(60))
    cfg = RefineConfig(progress=False)
    a = refine(noisy, body, cues, cfg).sequence
    for w in ("off", "auto", 50):
        b = refine_windowed(noisy, body, cues, cfg, window=w).sequence
        for k in ("global_orient", "body_pose", "transl", "t_w2c"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_windows_refine_a_recovered_camera():
    import torch

    from htd_refine.conventions import world_to_camera
    from htd_refine.cues.cues import cues_from_joints_cam

    body = SkeletonBody("smpl")
    clean = shaky_walk(T=180)
    d = clean.torch()
    Jc = world_to_camera(torch.as_tensor(world_coco(body, clean)), d["R_w2c"].double(), d["t_w2c"].double())
    cues = cues_from_joints_cam(Jc.numpy(), clean.K, clean.fps)
    init = smooth_camera(clean, 3.0).replace(
        body_pose=shaky_walk(T=180, noise=0.01).body_pose, meta={"camera": FROM_ROOTS}
    )
    cfg = RefineConfig(progress=False, camera=CameraConfig(smoothing=0.0))
    whole = refine(init, body, cues, cfg)
    win = refine_windowed(init, body, cues, cfg, window=60, lookahead=30)
    assert whole.camera["camera_refined"] and win.camera["camera_refined"]
    eps_w = win.sequence.t_w2c - init.t_w2c
    eps_o = whole.sequence.t_w2c - init.t_w2c
    assert np.abs(eps_w).max() > 1e-4  # the windows moved the camera ...
    assert np.corrcoef(eps_w.ravel(), eps_o.ravel())[0, 1] > 0.9  # ... as the whole solve does
    # at a seam the camera continues: no step larger than the whole solve's largest
    steps = np.linalg.norm(np.diff(win.sequence.t_w2c, axis=0), axis=-1)
    assert steps.max() < 1.5 * np.linalg.norm(np.diff(whole.sequence.t_w2c, axis=0), axis=-1).max()


def test_memory_check(monkeypatch):
    monkeypatch.setenv("HTD_REFINE_MEMORY_LIMIT_GB", "2")
    check_fits(10**6, "auto")  # windows: always fits
    check_fits(1000, "off")  # ~1 GB: fits in 2
    with pytest.raises(InputError, match=r"needs about 5\.[78] GB.*--window auto"):
        check_fits(10_000, "off", source="clip.npz")
    with pytest.raises(InputError, match="clip.npz"):
        check_fits(10_000, 20_000, source="clip.npz")  # one window bigger than the input = one piece
    assert estimate_whole_bytes(20_000) > 10e9  # the measurement: 10.6 GB over imports at 20,000 frames


def _npz(path, T):
    from htd_refine.detect.keypoints import project_coco17
    from htd_refine.io.npz import save_sequence_npz

    clean = make_walk(T)
    noisy = make_walk(T, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    kp = project_coco17(clean).astype(np.float32)
    save_sequence_npz(path, noisy.replace(kp2d=kp, kp2d_conf=np.full((T, 17), 0.9, np.float32)))


def test_cli_window_off_refused_before_work(tmp_path, monkeypatch, capsys):
    src, out = tmp_path / "in.npz", tmp_path / "out.npz"
    _npz(src, 2000)
    monkeypatch.setenv("HTD_REFINE_MEMORY_LIMIT_GB", "1")
    assert main(["refine", str(src), "-o", str(out), "--window", "off", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "in.npz" in err[0] and "--window off" in err[0] and "GB" in err[0]
    assert not out.exists()


def test_cli_window(tmp_path):
    src, out, rep = tmp_path / "in.npz", tmp_path / "out.npz", tmp_path / "rep.json"
    _npz(src, 240)
    assert main(["refine", str(src), "-o", str(out), "--window", "80", "--report", str(rep), "--quiet"]) == 0
    r = json.loads(rep.read_text())
    assert r["solver"]["windows"] == 3 and r["cues"] == "pva"
    with np.load(out) as z:
        assert z["joints_world"].shape == (240, 24, 3) and np.isfinite(z["joints_world"]).all()
    with pytest.raises(SystemExit) as e:
        main(["refine", str(src), "-o", str(out), "--window", "5"])
    assert e.value.code == 2


def test_windowed_iters0_no_postproc_is_the_input():
    """``--iters 0 --no-postproc`` writes the initialization itself, windowed or not (a camera recovered
    from roots is not smoothed either)."""
    body = SkeletonBody("smpl")
    noisy = make_walk(200, pose_noise=0.03, root_noise=0.015, orient_noise=0.02).replace(meta={"camera": FROM_ROOTS})
    cfg = RefineConfig(
        progress=False, solver=SolverConfig(iters=0), postproc=False, scale=ScaleConfig(calibration=False)
    )
    out = refine_windowed(noisy, body, None, cfg, window=60).sequence
    for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c"):
        np.testing.assert_array_equal(getattr(out, k), getattr(noisy, k))
