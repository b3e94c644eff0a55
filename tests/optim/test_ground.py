"""Feet on the ground (issue 21): the blended lock lets go without a pop, planted feet on the ground, no foot
point below it, the ground of a clean input, bad grounds."""
import math

import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import cues_from_joints_cam
from htd_refine.metrics.feet import Ground, parse_ground
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.ground import blended_lock, ground_targets, resolve_ground
from htd_refine.optim.postproc import PostprocConfig
from htd_refine.sequence import MotionSequence

FPS = 30.0


def test_blended_lock_releases_at_bounded_speed():
    T = 90
    P = np.zeros((T, 1, 3))
    P[:, 0, 0] = 0.001 * np.arange(T)  # the refined point drifts 1 mm/frame (0.03 m/s) ...
    p = np.ones((T, 1))
    p[60:] = 0.0  # ... is held for two seconds, then let go
    old = blended_lock(P, p, FPS, None)
    new = blended_lock(P, p, FPS, 0.07)
    assert np.abs(old[:60] - P[0]).max() < 1e-12 and np.abs(new[:60] - P[0]).max() < 1e-12  # held the same way
    v_old = np.linalg.norm(np.diff(old[:, 0], axis=0), axis=-1) * FPS
    v_new = np.linalg.norm(np.diff(new[:, 0], axis=0), axis=-1) * FPS
    assert v_old.max() > 1.5  # the paper's lock jumps 6 cm back in one frame: a pop
    assert v_new.max() <= 0.07 + 0.03 + 1e-9  # the release adds at most release_speed to the point's own speed
    assert np.abs(new[-1] - P[-1]).max() < 1e-9  # and it does get back to the motion


def test_blended_lock_holds_at_most_hold_max():
    T = 90
    P = np.zeros((T, 1, 3))
    P[:, 0, 0] = 0.005 * np.arange(T)  # the refined point moves 5 mm/frame (0.15 m/s) while "planted"
    p = np.ones((T, 1))
    held = blended_lock(P, p, FPS, 0.07, hold_max=0.1)
    d = np.linalg.norm(held[:, 0] - P[:, 0], axis=-1)
    assert np.abs(held[:20] - P[0]).max() < 1e-12  # held still for the first 10 cm
    assert d.max() <= 0.1 + 1e-12 and d[-1] == pytest.approx(0.1)  # then follows the motion 10 cm behind
    v = np.linalg.norm(np.diff(held[:, 0], axis=0), axis=-1) * FPS
    assert v.max() <= 0.15 + 1e-9  # never faster than the motion itself: no pop
    assert np.allclose(blended_lock(P, p, FPS, 0.07), P[:1], atol=1e-12, rtol=0)  # no limit: held throughout


def _targets(T=60):
    tg = np.zeros((T, 8, 3))
    tg[:, :, 1] = 0.5  # ankles / wrists up
    tg[:, 4:8, 1] = 0.0
    tg[:, 5, 0] = -0.2  # heels behind the toes
    tg[:, 7, 0] = -0.2
    return tg


def test_ground_targets_snap_planted_and_clamp_below():
    g = Ground(0.0)
    tg = _targets()
    tg[:, 4:6, 1] += 0.025  # the left foot floats 2.5 cm while planted
    tg[20:30, 6, 1] -= 0.04  # the right toe sinks 4 cm for ten frames while in the air
    p = np.zeros((60, 8))
    p[:, [0, 4, 5]] = 1.0  # the left foot is planted all along, the right one is not
    out, st = ground_targets(tg, p, g, blend_sigma=0.0)
    left = np.minimum(out[:, 4, 1], out[:, 5, 1])
    assert np.abs(left - 0.01).max() < 1e-9  # down to the ground's dead zone (1 cm), both points together
    assert np.allclose(out[:, 5, 1] - out[:, 4, 1], tg[:, 5, 1] - tg[:, 4, 1])  # foot shape kept
    assert np.allclose(out[:, 0, 1], 0.5 - 0.015)  # the ankle follows its foot
    assert out[:, 4:8, 1].min() >= -0.002 - 1e-12  # no foot point below the ground
    assert (
        out[25, 6, 1] == pytest.approx(-0.002) and out[25, 1, 1] == pytest.approx(0.5 + 0.038) and out[25, 2, 1] == 0.5
    )
    clean = _targets()
    same, _ = ground_targets(clean, p, g)
    assert np.abs(same - clean).max() < 1e-12  # feet already on the ground are left alone


def test_resolve_ground_bad_and_no_contact():
    feet = np.zeros((40, 4, 3))
    feet[..., 1] = np.linspace(0.3, 2.0, 40)[:, None]  # a jump: no foot is ever planted
    g, info = resolve_ground("auto", feet, np.zeros((40, 4)), FPS)
    assert info["used"] is False and info["method"].startswith("lowest foot points")
    assert resolve_ground(None, feet, np.zeros((40, 4)), FPS) == (None, {"method": "none", "used": False})
    with pytest.raises(ValueError, match="finite"):
        resolve_ground(float("nan"), feet, np.zeros((40, 4)), FPS)
    with pytest.raises(ValueError, match="--ground"):
        parse_ground("y=nan")


def standing(T=90):
    """A person standing still (feet planted) and waving the right arm, a tripod camera 4 m in front."""
    t = np.arange(T) / FPS
    pose = np.zeros((T, 23, 3))
    pose[:, 15, 2] = -1.2
    pose[:, 16, 2] = 1.0 + 0.5 * np.sin(2 * math.pi * 1.0 * t)
    pose[:, 18, 1] = 0.4 + 0.3 * np.sin(2 * math.pi * 1.0 * t + 0.5)
    transl = np.tile([0.0, 0.9, 0.0], (T, 1))
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))  # looks along -z, y down (OpenCV)
    C = np.array([0.0, 1.2, 4.0])
    tc = -np.einsum("tij,j->ti", R, C)
    K = np.tile(np.array([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]]), (T, 1, 1))
    f32 = lambda x: np.asarray(x, np.float32)  # noqa: E731
    return MotionSequence(global_orient=f32(np.zeros((T, 3))), body_pose=f32(pose.reshape(T, 69)), transl=f32(transl),
                          R_w2c=f32(R), t_w2c=f32(tc), K=f32(K), fps=FPS, family="smpl", image_size=(1920, 1080))


def test_clean_input_stays_clean_and_its_ground_is_found():
    body = SkeletonBody("smpl")
    seq = standing()
    o = pose_sequence(body, seq)
    d = seq.torch(dtype=torch.float64)
    cues = cues_from_joints_cam(world_to_camera(o.coco17.double(), d["R_w2c"], d["t_w2c"]).numpy(), seq.K, seq.fps)
    res = refine(seq, body, cues, RefineConfig(solver=SolverConfig(method="lm"), progress=False))
    o2 = pose_sequence(body, res.sequence)
    err = (o2.joints - o.joints).norm(dim=-1).max().item()
    assert err < 0.001, err  # exact motion + exact cues come back within 1 mm (every joint, every frame)
    g = res.contact["ground"]
    true_h = float(o.feet[..., 1].min())
    assert g["used"] and abs(g["height_m"] - true_h) < 0.005, (g, true_h)
    assert (o2.feet - o.feet).norm(dim=-1).max().item() < 0.001
    # --ground none leaves the ground out; a given level ground is reported as given
    off = refine(seq, body, cues, RefineConfig(solver=SolverConfig(method="lm"), progress=False,
                                               postproc_config=PostprocConfig(ground=None)))
    assert off.contact["ground"] == {"method": "none", "used": False}


def test_cli_ground_option_and_npz_fields(tmp_path, capsys):
    from htd_refine.cli import main
    from htd_refine.io.npz import save_sequence_npz

    src = tmp_path / "in.npz"
    save_sequence_npz(src, standing(60))
    out = tmp_path / "out.npz"
    assert main(["refine", str(src), "-o", str(out), "--cues", "none", "--quiet"]) == 0
    with np.load(out) as z:
        assert z["ground_normal"].shape == (3,) and np.isfinite(z["ground_height"]) and bool(z["ground_used"])
        assert str(z["ground_method"]) == "plane fit to planted feet"
    rep = tmp_path / "rep.json"
    assert main(["refine", str(src), "-o", str(out), "--cues", "none", "--quiet", "--report", str(rep)]) == 0
    import json

    feet = json.loads(rep.read_text())["feet"]
    assert feet["refined"]["pops"] == 0.0 and feet["input"]["pen_freq"] == 0.0 and feet["ground"]["method"]
    assert main(["refine", str(src), "-o", str(out), "--cues", "none", "--quiet", "--ground", "y=0.01"]) == 0
    with np.load(out) as z:
        assert float(z["ground_height"]) == pytest.approx(0.01) and str(z["ground_method"]) == "given"
    assert main(["refine", str(src), "-o", str(out), "--cues", "none", "--quiet", "--ground", "none"]) == 0
    with np.load(out) as z:
        assert "ground_height" not in z.files and str(z["ground_method"]) == "none"
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(["refine", str(src), "-o", str(tmp_path / "bad.npz"), "--ground", "y=nan"])
    assert e.value.code == 2 and "--ground" in capsys.readouterr().err
    assert not (tmp_path / "bad.npz").exists()


def test_ground_contact_weights():
    from htd_refine.optim.ground import ground_contact

    T = 30
    P = np.zeros((T, 8, 3))
    P[:, :4, 1] = 0.5
    P[:, 6:8, 1] = 0.1  # the right foot 10 cm up: no ground contact
    P[:, 4:6, 0] = 0.003 * np.arange(T)[:, None]  # the left foot on the floor sliding 0.09 m/s
    w = ground_contact(P, FPS, Ground(0.0), speed=0.3, height=0.02)
    assert np.allclose(w[1:, [4, 5, 0]], 0.7) and (w[:, [6, 7, 1, 2, 3]] == 0).all()
    P[:, 4:6, 1] = 0.03  # 3 cm up: halfway out of the contact band
    assert np.allclose(ground_contact(P, FPS, Ground(0.0), 0.3, 0.02)[1:, 4], 0.35)
