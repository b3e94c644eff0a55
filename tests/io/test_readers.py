"""Readers of HMR outputs, on synthetic files with each method's keys and shapes (+ real GVHMR files when present)."""
from __future__ import annotations

import os
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody
from htd_refine.body.betas import rest_pelvis
from htd_refine.conventions import world_to_camera
from htd_refine.core.errors import InputError
from htd_refine.core.geometry import extrinsics_from_roots, incam_to_world, invert_rigid, rotmat, world_to_incam
from htd_refine.data import data_dir
from htd_refine.io.gaps import fill_gaps
from htd_refine.io.inspect import describe
from htd_refine.io.readers import detect_format, read_input

DATA = data_dir()
GVHMR_DEMOS = (
    sorted((DATA / "hmr_outputs").glob("gvhmr_demo*/hmr4d_results.pt")) if (DATA / "hmr_outputs").is_dir() else []
)


# ---------------------------------------------------------------------------------------
# A synthetic ground truth: world motion + moving camera, and its camera-frame parameters.
# ---------------------------------------------------------------------------------------
def synth(T=24, family="smplx", seed=0):
    rng = np.random.default_rng(seed)
    nj = 21 if family != "smpl" else 23
    t = np.arange(T) / 30.0
    go_w = np.stack([0.1 * np.sin(t), 0.5 + 0.3 * t, 0.05 * np.cos(2 * t)], -1)
    transl_w = np.stack([0.8 * t, 1.2 + 0.02 * np.sin(5 * t), 0.3 * t], -1)
    body_pose = 0.2 * rng.standard_normal((T, nj * 3))
    yaw = 0.2 * t
    R_c2w = rotmat(np.stack([np.pi + 0.1 * np.ones(T), yaw, np.zeros(T)], -1))  # camera looking along the world
    c_centre = np.stack([0.5 * t, 1.5 * np.ones(T), -3.0 + 0.1 * t], -1)
    R_w2c, t_w2c = invert_rigid(R_c2w, c_centre)
    J0 = rest_pelvis(SkeletonBody(family))
    go_c, transl_c = world_to_incam(go_w, transl_w, R_w2c, t_w2c, J0)
    betas = 0.1 * rng.standard_normal(10)
    return dict(go_w=go_w, transl_w=transl_w, body_pose=body_pose, R_w2c=R_w2c, t_w2c=t_w2c, R_c2w=R_c2w,
                t_c2w=c_centre, go_c=go_c, transl_c=transl_c, betas=betas, J0=J0, T=T)


class Evil:
    """Unpickling this runs a shell command: a reader must refuse it."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def quiet(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **kw)


# ---------------------------------------------------------------------------------------
# Algebra
# ---------------------------------------------------------------------------------------
def test_root_algebra_round_trip():
    g = synth()
    R, t = extrinsics_from_roots(g["go_w"], g["transl_w"], g["go_c"], g["transl_c"], g["J0"])
    assert np.allclose(R, g["R_w2c"], atol=1e-9) and np.allclose(t, g["t_w2c"], atol=1e-9)
    go_w, tr_w = incam_to_world(g["go_c"], g["transl_c"], g["R_c2w"], g["t_c2w"], g["J0"])
    assert np.allclose(rotmat(go_w), rotmat(g["go_w"]), atol=1e-9) and np.allclose(tr_w, g["transl_w"], atol=1e-9)


def test_extrinsics_map_world_body_onto_incam_body():
    g = synth()
    body = SkeletonBody("smplx")
    f = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    body = body.double()
    jw = body(f(g["go_w"]), f(g["body_pose"]), f(g["transl_w"])).joints
    jc = body(f(g["go_c"]), f(g["body_pose"]), f(g["transl_c"])).joints
    R, t = extrinsics_from_roots(g["go_w"], g["transl_w"], g["go_c"], g["transl_c"], g["J0"])
    assert (world_to_camera(jw, f(R), f(t)) - jc).abs().max() < 1e-9


def test_fill_gaps_short_long_refuse():
    frames = np.array([0, 1, 2, 5, 6, 7, 8, 20, 21])
    rv = np.tile(np.array([[0.0, 0.0, 0.1]]), (9, 1)) * frames[:, None]
    lin = frames[:, None] * np.ones((9, 3))
    notes = []
    with pytest.warns(UserWarning, match="longest gap-free"):
        fr, rot, li = fill_gaps("f.npy", frames, {"r": rv}, {"x": lin}, notes)
    assert fr.tolist() == list(range(0, 9))
    assert np.allclose(li["x"][:, 0], fr) and np.allclose(rot["r"][:, 2], 0.1 * fr)  # slerp about one axis is linear
    assert any("filled 2 missing" in n for n in notes)
    with pytest.raises(InputError, match=r"f.npy: .*missing frames 9..19"):
        fill_gaps("f.npy", frames, {"r": rv}, {"x": lin}, [], long_gaps="refuse")


# ---------------------------------------------------------------------------------------
# GVHMR
# ---------------------------------------------------------------------------------------
def write_gvhmr_files(folder: Path, g, layout="flat", cm=False, drop=None, T_global=None):
    folder.mkdir(parents=True, exist_ok=True)
    T = g["T"]
    s = 100.0 if cm else 1.0
    tt = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    K = np.array([[1000.0, 0, 360], [0, 1000.0, 640], [0, 0, 1]])
    res = {
        "smpl_params_global": {"body_pose": tt(g["body_pose"]), "betas": tt(np.tile(g["betas"], (T, 1))),
                               "global_orient": tt(g["go_w"]), "transl": tt(g["transl_w"] * s)},
        "smpl_params_incam": {"body_pose": tt(g["body_pose"]), "betas": tt(np.tile(g["betas"], (T, 1))),
                              "global_orient": tt(g["go_c"]), "transl": tt(g["transl_c"] * s)},
        "K_fullimg": tt(np.tile(K, (T, 1, 1))),
        "net_outputs": {"model_output": {"pred_x": torch.zeros(1, T, 151)}},
    }
    if T_global is not None:
        res["smpl_params_global"]["transl"] = res["smpl_params_global"]["transl"][:T_global]
    if drop:
        del res[drop]
    torch.save(res, folder / "hmr4d_results.pt")
    kp = np.concatenate([np.random.default_rng(1).uniform(0, 700, (T, 17, 2)), np.full((T, 17, 1), 0.9)], -1)
    bbx = {"bbx_xyxy": tt(np.tile([10, 20, 300, 900], (T, 1))), "bbx_xys": tt(np.tile([155, 460, 900], (T, 1)))}
    if layout == "flat":
        torch.save(tt(kp), folder / "preprocess_vitpose.pt")
        torch.save(bbx, folder / "preprocess_bbx.pt")
    else:
        (folder / "preprocess").mkdir(exist_ok=True)
        torch.save(tt(kp), folder / "preprocess" / "vitpose.pt")
        torch.save(bbx, folder / "preprocess" / "bbx.pt")
    return folder / "hmr4d_results.pt", kp


def check_world(seq, g, atol=2e-5):
    assert np.allclose(rotmat(seq.global_orient), rotmat(g["go_w"]), atol=atol)
    assert np.allclose(seq.transl, g["transl_w"], atol=atol)
    assert np.allclose(seq.R_w2c, g["R_w2c"], atol=atol) and np.allclose(seq.t_w2c, g["t_w2c"], atol=atol)


@pytest.mark.parametrize("layout", ["flat", "folder"])
def test_gvhmr_reader(tmp_path, layout):
    g = synth()
    path, kp = write_gvhmr_files(tmp_path / "demo", g, layout)
    assert detect_format(path) == "gvhmr" and detect_format(path.parent) == "gvhmr"
    seq = read_input(path.parent)
    assert seq.family == "smplx" and seq.fps == 30 and seq.num_frames == g["T"]
    check_world(seq, g)
    assert np.allclose(seq.kp2d, kp[..., :2], atol=1e-3) and np.allclose(seq.kp2d_conf, 0.9)
    assert seq.meta["bbx_xyxy"].shape == (g["T"], 4)
    assert seq.image_size == (720, 1280) and any("estimated" in n for n in seq.meta["notes"])
    assert np.allclose(seq.meta["incam"]["transl"], g["transl_c"], atol=1e-5)
    assert np.allclose(seq.betas, g["betas"], atol=1e-6)
    assert seq.meta["track"] == 0 and seq.meta["tracks"][0]["frames"] == g["T"]
    assert "gvhmr" in describe(seq)


def test_gvhmr_truncated(tmp_path):
    path, _ = write_gvhmr_files(tmp_path, synth())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="hmr4d_results.pt: not a readable GVHMR result file"):
        read_input(path)


def test_gvhmr_mismatched_lengths(tmp_path):
    path, _ = write_gvhmr_files(tmp_path, synth(), T_global=10)
    with pytest.raises(InputError, match=r"hmr4d_results.pt: .*smpl_params_global.transl.*10"):
        read_input(path)


def test_gvhmr_nan(tmp_path):
    path, _ = write_gvhmr_files(tmp_path, synth())
    d = torch.load(path, weights_only=True)
    d["smpl_params_global"]["global_orient"][3, 1] = float("nan")
    torch.save(d, path)
    with pytest.raises(InputError, match=r"hmr4d_results.pt: field 'smpl_params_global.global_orient' has NaN/Inf at "
                                         r"indices \[3\]"):
        read_input(path)


def test_gvhmr_centimetres(tmp_path):
    g = synth()
    path, _ = write_gvhmr_files(tmp_path, g, cm=True)
    with pytest.warns(UserWarning, match="centimetres"):
        seq = read_input(path)
    check_world(seq, g)


def test_gvhmr_missing_camera(tmp_path):
    path, _ = write_gvhmr_files(tmp_path, synth(), drop="smpl_params_incam")
    with pytest.warns(UserWarning, match="static identity camera"):
        seq = read_input(path)
    assert np.allclose(seq.R_w2c, np.eye(3)) and "incam" not in seq.meta


def test_torch_file_with_code_refused(tmp_path):
    marker = tmp_path / "pwned"
    torch.save({"smpl_params_global": Evil(marker)}, tmp_path / "hmr4d_results.pt")
    with pytest.raises(InputError, match="refusing to load"):
        read_input(tmp_path / "hmr4d_results.pt")
    assert not marker.exists()


# ---------------------------------------------------------------------------------------
# TRAM
# ---------------------------------------------------------------------------------------
def write_tram(folder: Path, g, tracks: dict, cam=True, world=True, cm=False):
    """tracks: id → frame indices (subset of range(T))."""
    (folder / "hps").mkdir(parents=True, exist_ok=True)
    T = g["T"]
    s = 100.0 if cm else 1.0
    if cam:
        c = {"pred_cam_R": rotmat(np.zeros((T, 3))).astype(np.float32), "pred_cam_T": np.zeros((T, 3), np.float32),
             "img_focal": np.float32(900.0), "img_center": np.array([640.0, 360.0], np.float32)}
        if world:
            c["world_cam_R"] = g["R_c2w"].astype(np.float32)
            c["world_cam_T"] = (g["t_c2w"] * s).astype(np.float32)
        np.save(folder / "camera.npy", c)
    rot = rotmat(np.concatenate([g["go_c"][:, None], g["body_pose"].reshape(T, 23, 3)], 1))
    for k, fr in tracks.items():
        fr = np.asarray(fr, np.int64)
        np.save(
            folder / "hps" / f"hps_track_{k}.npy",
            {
                "pred_rotmat": rot[fr].astype(np.float32),
                "pred_shape": np.tile(g["betas"], (fr.size, 1)).astype(np.float32),
                "pred_trans": (g["transl_c"][fr, None] * s).astype(np.float32),
                "frame": fr,
            },
        )


def test_tram_reader_longest_track(tmp_path):
    g = synth(family="smpl")
    write_tram(tmp_path, g, {0: range(5), 1: range(g["T"])})
    assert detect_format(tmp_path) == "tram" and detect_format(tmp_path / "camera.npy") == "tram"
    seq = read_input(tmp_path / "camera.npy")
    assert seq.family == "smpl" and seq.body_pose.shape == (g["T"], 69)
    assert seq.meta["track"] == 1 and seq.meta["tracks"][0]["frames"] == 5
    check_world(seq, g)
    assert np.allclose(seq.K[0], [[900, 0, 640], [0, 900, 360], [0, 0, 1]])
    seq0 = read_input(tmp_path, track=0)
    assert seq0.num_frames == 5 and np.allclose(seq0.transl, g["transl_w"][:5], atol=2e-5)
    with pytest.raises(InputError, match="no track 7"):
        read_input(tmp_path, track=7)


def test_tram_gaps(tmp_path):
    g = synth(T=40, family="smpl")
    frames = [f for f in range(40) if f not in (3, 4) and not 20 <= f < 28]  # short gap 3..4, long gap 20..27
    write_tram(tmp_path, g, {0: frames})
    with pytest.warns(UserWarning):
        seq = read_input(tmp_path)
    assert list(seq.meta["frames"]) == list(range(0, 20))
    assert any("longest gap-free segment" in n for n in seq.meta["notes"])
    assert np.allclose(seq.transl[[0, 1, 2, 5]], g["transl_w"][[0, 1, 2, 5]], atol=2e-5)
    assert np.linalg.norm(seq.transl[3] - g["transl_w"][3]) < 0.02  # interpolated in camera frame
    with pytest.raises(InputError, match="missing frames 20..27"):
        quiet(read_input, tmp_path, long_gaps="refuse")


def test_tram_empty_track_and_first_camera_world(tmp_path):
    g = synth(family="smpl")
    write_tram(tmp_path, g, {0: range(g["T"]), 1: []}, world=False)
    seq = read_input(tmp_path)
    assert any("first camera" in n for n in seq.meta["notes"])
    with pytest.raises(InputError, match="empty track"):
        read_input(tmp_path, track=1)


def test_tram_centimetres_and_no_camera(tmp_path):
    g = synth(family="smpl")
    write_tram(tmp_path / "a", g, {0: range(g["T"])}, cm=True)
    with pytest.warns(UserWarning, match="centimetres"):
        seq = read_input(tmp_path / "a")
    check_world(seq, g)
    write_tram(tmp_path / "b", g, {0: range(g["T"])}, cam=False)
    with pytest.warns(UserWarning, match="static identity camera"):
        seq = read_input(tmp_path / "b", format="tram")
    assert np.allclose(seq.transl, g["transl_c"], atol=1e-5)


def test_tram_pickle_with_code_refused(tmp_path):
    g = synth(family="smpl")
    write_tram(tmp_path, g, {0: range(g["T"])})
    marker = tmp_path / "pwned"
    np.save(tmp_path / "camera.npy", np.array({"pred_cam_R": Evil(marker)}, dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match=r"camera.npy: refusing to load .*posix.system|camera.npy: refusing to load"):
        read_input(tmp_path)
    assert not marker.exists()


# ---------------------------------------------------------------------------------------
# WHAM
# ---------------------------------------------------------------------------------------
def wham_track(g, fr):
    fr = np.asarray(fr, np.int64)
    T = fr.size
    return {"pose": np.concatenate([g["go_c"], g["body_pose"]], 1)[fr].astype(np.float32),
            "trans": g["transl_c"][fr].astype(np.float32),
            "pose_world": np.concatenate([g["go_w"], g["body_pose"]], 1)[fr].astype(np.float32),
            "trans_world": g["transl_w"][fr].astype(np.float32),
            "betas": np.tile(g["betas"], (T, 1)).astype(np.float32), "verts": np.zeros((T, 10, 3), np.float32),
            "frame_ids": fr}


def test_wham_reader(tmp_path):
    joblib = pytest.importorskip("joblib")
    g = synth(family="smpl")
    joblib.dump({0: wham_track(g, range(6)), 3: wham_track(g, range(2, g["T"]))}, tmp_path / "wham_output.pkl")
    kp = np.random.default_rng(0).uniform(0, 500, (g["T"], 17, 3))
    torch.save({3: {"frame_id": np.arange(g["T"]), "keypoints": kp, "bbox": np.zeros((g["T"], 4))}},
               tmp_path / "tracking_results.pth")
    assert detect_format(tmp_path) == "wham"
    with pytest.warns(UserWarning, match="WHAM saves no intrinsics"):
        seq = read_input(tmp_path / "wham_output.pkl")
    assert seq.meta["track"] == 3 and seq.num_frames == g["T"] - 2 and set(seq.meta["tracks"]) == {0, 3}
    sub = {k: (v[2:] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == g["T"] else v) for k, v in g.items()}
    check_world(seq, sub)
    assert np.allclose(seq.kp2d, kp[2:, :, :2], atol=1e-3)
    assert seq.K[0, 0, 0] == pytest.approx(np.hypot(1920, 1080))


def test_wham_pickle_with_code_refused(tmp_path):
    marker = tmp_path / "pwned"
    with open(tmp_path / "wham_output.pkl", "wb") as fh:
        pickle.dump({0: {"pose": Evil(marker)}}, fh)
    with pytest.raises(InputError, match="refusing to load"):
        read_input(tmp_path / "wham_output.pkl")
    assert not marker.exists()


def test_wham_mismatched_and_empty(tmp_path):
    pytest.importorskip("joblib")
    import joblib

    g = synth(family="smpl")
    t = wham_track(g, range(g["T"]))
    t["trans_world"] = t["trans_world"][:-3]
    joblib.dump({0: t}, tmp_path / "wham_output.pkl")
    with pytest.raises(InputError, match=r"different numbers of frames .*'\[0\].trans_world': 21"):
        quiet(read_input, tmp_path)
    e = {k: v[:0] for k, v in wham_track(g, range(g["T"])).items()}
    joblib.dump({0: e}, tmp_path / "wham_output.pkl")
    with pytest.raises(InputError, match="empty track"):
        quiet(read_input, tmp_path)


# ---------------------------------------------------------------------------------------
# Human3R
# ---------------------------------------------------------------------------------------
def write_human3r(folder: Path, people: list, c2w_R, c2w_t, K_in, cm=False):
    """people: list over frames of lists of (go_c, body_pose63, transl_c, betas)."""
    (folder / "smpl").mkdir(parents=True, exist_ok=True)
    body = SkeletonBody("smplx").double()
    s = 100.0 if cm else 1.0
    for i, ps in enumerate(people):
        n = len(ps)
        rv = np.zeros((n, 53, 3))
        head = np.zeros((n, 3))
        for p, (go, bp, tr, _) in enumerate(ps):
            rv[p, 0], rv[p, 1:22] = go, bp.reshape(21, 3)
            j = body(torch.tensor(go[None]), torch.tensor(bp[None]), torch.tensor(tr[None])).joints[0, 15].numpy()
            head[p] = j * s
        c2w = np.eye(4)
        c2w[:3, :3], c2w[:3, 3] = c2w_R[i], c2w_t[i] * s
        np.savez(folder / "smpl" / f"{i:06d}.npz", rotvec=rv.astype(np.float32), transl=head.astype(np.float32),
                 shape=np.array([q[3] for q in ps]).reshape(n, 10).astype(np.float32), cam2world=c2w, intrinsics=K_in)


def human3r_case(g):
    T = g["T"]
    people = []
    for i in range(T):
        ps = [(g["go_c"][i], g["body_pose"][i], g["transl_c"][i], g["betas"])]
        if i < 10:  # a second, shorter person
            ps.append((g["go_c"][i], g["body_pose"][i], g["transl_c"][i] + [1, 0, 0], g["betas"]))
        people.append(ps)
    K_in = np.array([[500.0, 0, 144], [0, 500.0, 256], [0, 0, 1]])  # 288x512 network input
    return people, K_in


def test_human3r_reader(tmp_path):
    g = synth()
    people, K_in = human3r_case(g)
    write_human3r(tmp_path, people, g["R_c2w"], g["t_c2w"], K_in)
    assert detect_format(tmp_path) == "human3r" and detect_format(tmp_path / "smpl" / "000003.npz") == "human3r"
    seq = read_input(tmp_path, image_size=(720, 1280))
    assert seq.meta["track"] == 0 and seq.meta["tracks"][1]["frames"] == 10
    assert any("first camera, not gravity-aligned" in n for n in seq.meta["notes"])
    check_world(seq, g, atol=5e-5)
    assert np.allclose(seq.K[0], [[1250, 0, 360], [0, 1250, 640], [0, 0, 1]])
    assert seq.image_size == (720, 1280)
    with pytest.warns(UserWarning, match="full image size unknown"):
        seq1 = read_input(tmp_path, track=1)
    assert seq1.num_frames == 10 and np.allclose(seq1.K[0], K_in)
    assert "Human3R world is the first camera" in describe(seq1)


def test_human3r_centimetres_and_gap(tmp_path):
    g = synth()
    people, K_in = human3r_case(g)
    write_human3r(tmp_path, people, g["R_c2w"], g["t_c2w"], K_in, cm=True)
    (tmp_path / "smpl" / "000012.npz").unlink()
    with pytest.warns(UserWarning, match="centimetres"):
        seq = read_input(tmp_path, image_size=(720, 1280))
    assert seq.num_frames == g["T"]
    keep = [i for i in range(g["T"]) if i != 12]
    assert np.allclose(seq.transl[keep], g["transl_w"][keep], atol=5e-5)
    assert np.linalg.norm(seq.transl[12] - g["transl_w"][12]) < 0.02


def test_detect_format_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        detect_format(tmp_path / "nope.pt")
    with pytest.raises(InputError, match="no known HMR output"):
        detect_format(tmp_path)
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(InputError, match="neither"):
        detect_format(tmp_path / "x.npz")


# ---------------------------------------------------------------------------------------
# Real GVHMR outputs (skipped without the shared data)
# ---------------------------------------------------------------------------------------
@pytest.fixture(params=GVHMR_DEMOS or ["self-made"], ids=lambda p: getattr(getattr(p, "parent", None), "name", p))
def gvhmr_path(request, tmp_path):
    """Each real GVHMR demo output, or (fresh clone, no ../shared) a self-made one (tests/helpers/selfmade.py)."""
    if request.param == "self-made":
        from tests.helpers.selfmade import gvhmr_folder

        return gvhmr_folder(tmp_path / "gvhmr")
    return request.param


def test_real_gvhmr_extrinsics_reproject_incam(gvhmr_path):
    path = gvhmr_path
    seq = read_input(path)
    body = SkeletonBody("smplx")
    d = seq.torch()
    jw = body(d["global_orient"], d["body_pose"], d["transl"]).joints
    ic = seq.meta["incam"]
    jc = body(torch.as_tensor(ic["global_orient"]), d["body_pose"], torch.as_tensor(ic["transl"])).joints
    assert (world_to_camera(jw, d["R_w2c"], d["t_w2c"]) - jc).abs().max() < 1e-4
    assert seq.image_size == (720, 1280) and seq.kp2d is not None and "bbx_xyxy" in seq.meta
    assert "frames: " in describe(path)
