"""Cue container, npz I/O and exact cues."""
import numpy as np
import pytest

from htd_refine.core.errors import InputError
from htd_refine.cues.cues import Cues, cues_from_joints_cam, cues_from_sequence, load_cues_npz, save_cues_npz
from htd_refine.sequence import MotionSequence

K = np.array([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]])


def linear_joints(T=10, fps=30.0, v=(0.3, -0.1, 0.6)):
    base = np.random.default_rng(0).normal(size=(17, 3)) * 0.3 + [0, 0, 4]
    t = np.arange(T)[:, None, None] / fps
    return base[None] + t * np.asarray(v)[None, None]


def test_exact_cues_constant_velocity():
    J = linear_joints()
    c = cues_from_joints_cam(J, K, 30.0)
    assert c.vel.shape == (10, 17, 3) and c.acc.shape == (10, 17, 3)
    np.testing.assert_allclose(c.vel[1:], np.broadcast_to([0.3, -0.1, 0.6], (9, 17, 3)), atol=1e-5)
    assert np.abs(c.vel[0]).max() == 0  # invalid frame
    np.testing.assert_allclose(c.acc, 0, atol=1e-3)
    # projection: u = fx x / z + cx
    np.testing.assert_allclose(c.kp2d[..., 0], 1000 * J[..., 0] / J[..., 2] + 960, rtol=1e-5)
    assert c.fps == 30.0 and c.kp2d_conf.shape == (10, 17)


def test_save_load_round_trip(tmp_path):
    c = cues_from_joints_cam(linear_joints(), K, 30.0)
    c = c.replace(vel_conf=np.full((10, 17), 0.5, np.float32))
    path = save_cues_npz(tmp_path / "c.npz", c)
    d = load_cues_npz(path)
    for name in ("kp2d", "kp2d_conf", "vel", "acc", "vel_conf"):
        np.testing.assert_allclose(getattr(d, name), getattr(c, name))
    assert d.acc_conf is None and d.fps == 30.0
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_optional_fields(tmp_path):
    np.savez(tmp_path / "v.npz", vel=np.zeros((5, 17, 3)), fps=25.0)
    c = load_cues_npz(tmp_path / "v.npz")
    assert c.kp2d is None and c.acc is None and c.num_frames == 5


def test_nan_allowed_only_in_invalid_frames(tmp_path):
    vel = np.zeros((6, 17, 3))
    vel[0] = np.nan
    acc = np.zeros((6, 17, 3))
    acc[[0, -1]] = np.nan
    np.savez(tmp_path / "ok.npz", vel=vel, acc=acc)
    c = load_cues_npz(tmp_path / "ok.npz")
    assert np.isfinite(c.vel).all() and np.isfinite(c.acc).all()
    vel[3, 2, 1] = np.nan
    np.savez(tmp_path / "bad.npz", vel=vel)
    with pytest.raises(InputError, match=r"bad\.npz.*'vel'.*\[3\]"):
        load_cues_npz(tmp_path / "bad.npz")


@pytest.mark.parametrize("arrays, pattern", [
    (dict(kp2d=np.zeros((5, 16, 2))), "'kp2d' has shape"),
    (dict(kp2d=np.zeros((5, 17, 2)), vel=np.zeros((4, 17, 3))), "disagree on the number of frames"),
    (dict(kp2d=np.zeros((5, 17, 2)), kp2d_conf=np.full((5, 17), 2.0)), "'kp2d_conf' must lie in"),
    (dict(fps=30.0), "no cue fields"),
    (dict(vel=np.zeros((5, 17, 3)), fps=np.zeros(2)), "'fps' must be a scalar"),
    (dict(vel=np.zeros((5, 17, 3)), fps=-1.0), "'fps' must be positive"),
    (dict(vel_conf=np.ones((5, 17)), kp2d=np.zeros((5, 17, 2))), "'vel_conf' given without 'vel'"),
])
def test_bad_files_name_file_and_field(tmp_path, arrays, pattern):
    p = tmp_path / "cues.npz"
    np.savez(p, **arrays)
    with pytest.raises(InputError, match=pattern) as e:
        load_cues_npz(p)
    assert "cues.npz" in str(e.value)


def test_unreadable_and_missing(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_cues_npz(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_text("not an npz")
    with pytest.raises(InputError, match="junk.npz: not a readable npz"):
        load_cues_npz(tmp_path / "junk.npz")


def test_cues_from_sequence_and_check_against():
    T = 8
    seq = MotionSequence(global_orient=np.zeros((T, 3)), body_pose=np.zeros((T, 69)), transl=np.zeros((T, 3)),
                         R_w2c=np.tile(np.eye(3), (T, 1, 1)), t_w2c=np.zeros((T, 3)), K=K, fps=30.0,
                         kp2d=np.ones((T, 17, 2)), kp2d_conf=np.full((T, 17), 0.7))
    c = cues_from_sequence(seq)
    assert c.vel is None and c.acc is None and c.kp2d.shape == (T, 17, 2)
    np.testing.assert_allclose(c.kp2d_conf, 0.7, rtol=1e-6)
    c.check_against(T, 30.0)
    with pytest.raises(InputError, match="8 frames, the sequence has 9"):
        c.check_against(9, 30.0)
    with pytest.raises(InputError, match="'fps' is 30"):
        c.check_against(T, 25.0)
    Cues(fps=30.0).check_against(T, 30.0)  # empty cues fit anything
