"""``refine --camera FILE``: another method's camera, the world motion re-expressed in its world."""
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.core.errors import InputError
from htd_refine.io.camera_file import load_camera_file, rebase_on_camera
from htd_refine.optim.camera import GIVEN, camera_smoothing_sigma
from tests.helpers.walks import coco, shaky_walk


def _other_world_camera(seq, scale=1.0, seed=1):
    """The same physical cameras in another world frame (rigid change) whose metric scale is ``scale``."""
    rng = np.random.default_rng(seed)
    A = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    b = rng.normal(size=3)
    R = seq.R_w2c.astype(np.float64)
    C = -np.einsum("tji,tj->ti", R, seq.t_w2c.astype(np.float64))
    C2 = scale * (C @ A.T) + b  # camera centres in the new world
    R2 = R @ A.T  # world' -> camera: undo A, then the old world-to-camera rotation
    return R2, -np.einsum("tij,tj->ti", R2, C2)


def _cam_joints(body, seq):
    d = seq.torch()
    return world_to_camera(torch.as_tensor(coco(body, seq)), d["R_w2c"].double(), d["t_w2c"].double()).numpy()


def test_npz_camera_keeps_the_in_camera_motion(tmp_path):
    body = SkeletonBody("smpl")
    seq = shaky_walk(T=40, noise=0.01)
    R2, t2 = _other_world_camera(seq)
    path = tmp_path / "cam.npz"
    np.savez(path, R_w2c=R2, t_w2c=t2, K=seq.K[0])
    J0 = body.rest_pelvis().detach().double().numpy()
    out = rebase_on_camera(seq, load_camera_file(path), J0)
    np.testing.assert_allclose(out.R_w2c, R2, atol=1e-6)
    # every joint lands where it was in each camera (and so on the image): mm-level float32 agreement
    np.testing.assert_allclose(_cam_joints(body, out), _cam_joints(body, seq), atol=2e-4)
    np.testing.assert_array_equal(out.body_pose, seq.body_pose)
    # the same physical cameras, so the world motion is the old one moved rigidly: pelvis paths have equal lengths
    L = lambda s: np.linalg.norm(np.diff(s.transl.astype(np.float64), axis=0), axis=-1).sum()  # noqa: E731
    assert L(out) == pytest.approx(L(seq), rel=1e-3)
    assert out.meta["camera"] == GIVEN and out.meta["camera_file"] == str(path)
    assert camera_smoothing_sigma("auto", out) == 0.0  # a given camera is never smoothed under auto


def test_tram_camera_npy_and_frame_indexing(tmp_path):
    body = SkeletonBody("smpl")
    seq = shaky_walk(T=30)
    seq = seq.replace(meta={**seq.meta, "frames": np.arange(5, 35)})
    R2, t2 = _other_world_camera(seq, scale=1.3)
    # a whole video's cameras (40 frames), camera-to-world as TRAM stores them
    Rall = np.concatenate([np.repeat(R2[:1], 5, 0), R2, np.repeat(R2[-1:], 5, 0)])
    tall = np.concatenate([np.repeat(t2[:1], 5, 0), t2, np.repeat(t2[-1:], 5, 0)])
    Rc = np.transpose(Rall, (0, 2, 1))
    np.save(tmp_path / "camera.npy", {"world_cam_R": Rc, "world_cam_T": -np.einsum("tij,tj->ti", Rc, tall),
                                      "img_focal": 1400.0, "img_center": np.array([960.0, 540.0])})
    cam = load_camera_file(tmp_path)  # the folder works too
    assert cam.num_frames == 40 and cam.kind == "tram" and cam.K[0, 0] == 1400.0
    out = rebase_on_camera(seq, cam, body.rest_pelvis().detach().double().numpy())
    np.testing.assert_allclose(out.R_w2c, R2, atol=1e-6)
    np.testing.assert_allclose(_cam_joints(body, out), _cam_joints(body, seq), atol=2e-4)
    # the layout is scaled by 1.3 in the new world: the pelvis path is 1.3x longer
    L = lambda s: np.linalg.norm(np.diff(s.transl.astype(np.float64), axis=0), axis=-1).sum()  # noqa: E731
    assert L(out) / L(seq) == pytest.approx(1.3, rel=0.05)


def test_bad_camera_files_are_clear_errors(tmp_path):
    body = SkeletonBody("smpl")
    seq = shaky_walk(T=20)
    J0 = body.rest_pelvis().detach().double().numpy()
    np.savez(tmp_path / "short.npz", R_w2c=seq.R_w2c[:10], t_w2c=seq.t_w2c[:10])
    with pytest.raises(InputError, match="short.npz: 10 cameras for an input of 20 frames"):
        rebase_on_camera(seq, load_camera_file(tmp_path / "short.npz"), J0)
    np.savez(tmp_path / "nor.npz", t_w2c=seq.t_w2c)
    with pytest.raises(InputError, match="nor.npz: missing field 'R_w2c'"):
        load_camera_file(tmp_path / "nor.npz")
    bad = seq.R_w2c.copy()
    bad[3] *= 2
    np.savez(tmp_path / "notrot.npz", R_w2c=bad, t_w2c=seq.t_w2c)
    with pytest.raises(InputError, match="not a rotation at frames \\[3\\]"):
        load_camera_file(tmp_path / "notrot.npz")
    nan = seq.t_w2c.copy()
    nan[2, 0] = np.nan
    np.savez(tmp_path / "nan.npz", R_w2c=seq.R_w2c, t_w2c=nan)
    with pytest.raises(InputError, match="'t_w2c' has NaN"):
        load_camera_file(tmp_path / "nan.npz")
    with pytest.raises(InputError, match="no such camera file"):
        load_camera_file(tmp_path / "absent.npz")


def test_cli_refine_with_camera_file(tmp_path, capsys):
    from htd_refine.cli import main
    from htd_refine.io.npz import save_sequence_npz

    seq = shaky_walk(T=30, noise=0.01)
    src, cam, out = tmp_path / "in.npz", tmp_path / "cam.npz", tmp_path / "out.npz"
    save_sequence_npz(src, seq)
    R2, t2 = _other_world_camera(seq, scale=1.2)
    np.savez(cam, R_w2c=R2, t_w2c=t2)
    assert (
        main(["refine", str(src), "-o", str(out), "--camera", str(cam), "--iters", "5", "--cues", "none", "--quiet"])
        == 0
    )
    assert "camera: given from" in capsys.readouterr().out
    with np.load(out) as z:
        assert str(z["camera_source"]) == GIVEN and float(z["camera_smoothing_sigma_frames"]) == 0.0
        assert str(z["camera_file"]) == str(cam)
        np.testing.assert_allclose(z["R_w2c"], R2, atol=1e-5)
    assert (
        main(["refine", str(src), "-o", str(tmp_path / "o2.npz"), "--camera", str(tmp_path / "none.npz"), "--quiet"])
        == 2
    )
