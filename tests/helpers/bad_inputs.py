"""Bad-input test kit: small valid inputs of every format (each mutated by a case), the runner that checks a
refusal, the case table's decorator, and the Hypothesis strategies of the reader fuzzing.

A case asserts: exit code 2; no traceback; the message names the file (or option) and the field; nothing
written at the output path (no temporary left either); every input file unchanged; no code executed (a
marker file never appears); no NumPy reprs or temporary-file names in the message. Cases run in-process
through ``htd_refine.cli.main`` (fast). The tables live by reader: tests/io/readers/test_<reader>.py,
tests/io/test_npz.py, tests/cues/test_cues_bad_inputs.py, tests/commands/test_<command>_bad_inputs.py, ...
"""
from __future__ import annotations

import hashlib
import os
import pickle
import warnings
from pathlib import Path

import numpy as np
import torch
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from htd_refine.cli import main
from htd_refine.core.errors import InputError
from htd_refine.core.geometry import rotmat

T = 8


class Marker:
    """Unpickling this creates a file: the test fails if that file ever appears."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


# ---------------------------------------------------------------------------------------
# Valid inputs of every format (small), each mutated by the cases below
# ---------------------------------------------------------------------------------------
def motion(n=T, nj=23, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    go = np.stack([np.pi + 0.05 * np.sin(t), 0.3 * t, 0.02 * np.cos(t)], -1)
    bp = 0.1 * rng.standard_normal((n, nj * 3))
    tr = np.stack([0.5 * t, 0.1 + 0.01 * t, 3.0 + 0.2 * t], -1)  # 3 m in front of an identity camera
    return go, bp, tr


def npz_fields(n=T, family="smpl"):
    go, bp, tr = motion(n, 23 if family == "smpl" else 21)
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return dict(global_orient=go, body_pose=bp, transl=tr, R_w2c=np.tile(np.eye(3), (n, 1, 1)), t_w2c=np.zeros((n, 3)),
                K=np.tile(K, (n, 1, 1)), fps=np.float64(30.0), family=np.str_(family),
                image_size=np.array([1280, 720]), betas=np.zeros(10),
                kp2d=np.full((n, 17, 2), 300.0), kp2d_conf=np.full((n, 17), 0.9))


def write_npz(folder: Path, n=T, name="in.npz", **changes):
    f = npz_fields(n)
    f.update(changes)
    f = {k: v for k, v in f.items() if v is not None}
    p = folder / name
    np.savez(p, **f)
    return p


def write_gvhmr(folder: Path, n=T, K=None, **changes):
    go, bp, tr = motion(n, 21)
    params = {
        "global_orient": torch.tensor(go, dtype=torch.float32),
        "body_pose": torch.tensor(bp, dtype=torch.float32),
        "transl": torch.tensor(tr, dtype=torch.float32),
        "betas": torch.zeros(n, 10),
    }
    Kf = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]) if K is None else K
    data = {
        "smpl_params_global": dict(params),
        "smpl_params_incam": dict(params),
        "K_fullimg": torch.tensor(np.tile(Kf, (n, 1, 1)), dtype=torch.float32),
        "net_outputs": {"x": torch.zeros(2)},
    }
    for k, v in changes.items():
        sect, _, field = k.partition(".")
        if field:
            data[sect][field] = v
        else:
            data[sect] = v
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(data, folder / "hmr4d_results.pt")
    return folder / "hmr4d_results.pt"


def write_tram(folder: Path, n=T, cam_changes=None, hps_changes=None):
    (folder / "hps").mkdir(parents=True, exist_ok=True)
    go, bp, tr = motion(n)
    cam = {"world_cam_R": np.tile(np.eye(3), (n, 1, 1)).astype(np.float32), "world_cam_T": np.zeros((n, 3), np.float32),
           "img_focal": np.float32(900.0), "img_center": np.array([640.0, 360.0], np.float32)}
    cam.update(cam_changes or {})
    np.save(folder / "camera.npy", np.array(cam, dtype=object), allow_pickle=True)
    hps = {
        "pred_rotmat": rotmat(np.concatenate([go[:, None], bp.reshape(n, 23, 3)], 1)).astype(np.float32),
        "pred_shape": np.zeros((n, 10), np.float32),
        "pred_trans": tr[:, None].astype(np.float32),
        "frame": np.arange(n),
    }
    hps.update(hps_changes or {})
    np.save(folder / "hps" / "hps_track_0.npy", np.array(hps, dtype=object), allow_pickle=True)
    return folder


def wham_track(n=T):
    go, bp, tr = motion(n)
    pose = np.concatenate([go, bp], 1).astype(np.float32)
    return {
        "pose": pose,
        "trans": tr.astype(np.float32),
        "pose_world": pose.copy(),
        "trans_world": tr.astype(np.float32),
        "betas": np.zeros((n, 10), np.float32),
        "frame_ids": np.arange(n),
    }


def write_wham(folder: Path, n=T, **changes):
    folder.mkdir(parents=True, exist_ok=True)
    t = wham_track(n)
    t.update(changes)
    p = folder / "wham_output.pkl"
    try:
        import joblib

        joblib.dump({0: t}, p)
    except ImportError:  # a plain pickle is read the same way
        p.write_bytes(pickle.dumps({0: t}, protocol=4))
    return p


def write_human3r(folder: Path, n=T, frame_changes=None):
    (folder / "smpl").mkdir(parents=True, exist_ok=True)
    go, bp, tr = motion(n, 21)
    for i in range(n):
        rv = np.zeros((1, 53, 3), np.float32)
        rv[0, 0], rv[0, 1:22] = go[i], bp[i].reshape(21, 3)
        d = dict(rotvec=rv, transl=(tr[i] + [0, -0.5, 0])[None].astype(np.float32), shape=np.zeros((1, 10), np.float32),
                 cam2world=np.eye(4), intrinsics=np.array([[500.0, 0, 144], [0, 500.0, 256], [0, 0, 1]]))
        d.update((frame_changes or {}).get(i, {}))
        np.savez(folder / "smpl" / f"{i:06d}.npz", **d)
    return folder


def write_cues(folder: Path, n=T, **changes):
    f = dict(kp2d=np.full((n, 17, 2), 300.0, np.float32), kp2d_conf=np.ones((n, 17), np.float32),
             vel=np.zeros((n, 17, 3), np.float32), acc=np.zeros((n, 17, 3), np.float32), fps=np.float64(30))
    f.update(changes)
    p = folder / "cues.npz"
    np.savez(p, **{k: v for k, v in f.items() if v is not None})
    return p


def write_eval(folder: Path, name, n=T, **changes):
    rng = np.random.default_rng(1)
    j = np.cumsum(0.01 * rng.standard_normal((n, 24, 3)), 0) + [0, 1, 3]
    f = dict(joints_world=j, R_w2c=np.tile(np.eye(3), (n, 1, 1)), t_w2c=np.zeros((n, 3)), fps=np.float64(30))
    f.update(changes)
    p = folder / name
    np.savez(p, **{k: v for k, v in f.items() if v is not None})
    return p


def write_keypoints(folder: Path, n=T, **changes):
    f = dict(kp2d=np.full((n, 17, 3), 300.0, np.float32), K=np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]),
             fps=np.float64(30))
    f.update(changes)
    p = folder / "kp.npz"
    np.savez(p, **{k: v for k, v in f.items() if v is not None})
    return p


# ---------------------------------------------------------------------------------------
# Running a case
# ---------------------------------------------------------------------------------------
FAST = ["--iters", "1", "--no-postproc", "--cues", "none", "--quiet"]


def snapshot(folder: Path) -> dict:
    return {p: (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mode) for p in sorted(folder.rglob("*"))
            if p.is_file()}


def run_main(argv, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:  # argparse
            rc = e.code
    cap = capsys.readouterr()
    return rc, cap.err


def check_refused(argv, capsys, tmp_path, names, out=None, marker=None):
    """Run; assert exit 2, one clean line naming ``names``, nothing written, inputs unchanged, no marker."""
    before = snapshot(tmp_path)
    rc, err = run_main(argv, capsys)
    assert rc == 2, f"exit {rc}: {err}"
    assert "Traceback" not in err, err
    assert "internal error" not in err, err
    for n in names:
        assert str(n) in err, f"{n!r} not named in: {err}"
    assert "np.int64(" not in err and "np.float" not in err and "array(" not in err, err
    assert ".htd-" not in err, err
    after = snapshot(tmp_path)
    if out is not None:
        assert not Path(out).exists() or Path(out) in before, f"{out} was written"
    new = [p for p in after if p not in before]
    assert not new, f"files written: {new}"
    changed = [p for p in before if after.get(p) != before[p]]
    assert not changed, f"inputs changed: {changed}"
    if marker is not None:
        assert not Path(marker).exists(), "code from the input ran"
    return err


def case_decorator(cases: dict):
    """``@case(name)`` registers ``build(tmp, marker) -> (argv, names the message must contain, output or None)``."""
    def case(name):
        def deco(fn):
            cases[name] = fn
            return fn
        return deco
    return case


def run_case(build, tmp_path, capsys):
    """Build one case in ``tmp_path`` and check that the CLI refuses it cleanly."""
    marker = tmp_path / "pwned"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        argv, names, out = build(tmp_path, marker)
    check_refused(argv, capsys, tmp_path, names, out=out, marker=marker)


# A zero matrix and a reflection where a rotation belongs.
BAD_ROTATIONS = {"zero": np.zeros((T, 3, 3)), "reflection": np.tile(np.diag([1.0, 1.0, -1.0]), (T, 1, 1))}
# Text, bytes and object arrays where numbers belong.
BAD_VALUES = {"text": lambda shape: np.full(shape, "0.1"), "bytes": lambda shape: np.full(shape, b"0.1"),
              "object": lambda shape: np.array([{"a": 1}] * int(np.prod(shape)), dtype=object).reshape(shape)}


# ---- 1. code execution ---------------------------------------------------------------
def _evil_wham(d, m):
    d.mkdir(parents=True, exist_ok=True)
    t = wham_track()
    t["verts"] = np.array([Marker(m), 1], dtype=object)
    p = d / "wham_output.pkl"
    try:
        import joblib

        joblib.dump({0: t}, p)  # joblib writes the object array as a nested pickle after its record
    except ImportError:
        p.write_bytes(pickle.dumps({0: t}))
    return p


# ---------------------------------------------------------------------------------------
# Property-based fuzzing of every reader: InputError or a finite sequence, nothing else
# ---------------------------------------------------------------------------------------

# 25 examples per reader in CI (deterministic); HTD_FUZZ_EXAMPLES=500 explores more, with fresh randomness
_N_FUZZ = int(os.environ.get("HTD_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=_N_FUZZ, deadline=None, suppress_health_check=list(HealthCheck),
                derandomize="HTD_FUZZ_EXAMPLES" not in os.environ, database=None)

_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -1.0, 1e30, 1e300, 3.0, 100.0, -1e-9]),
)


@st.composite
def _array(draw, shape):
    kind = draw(st.sampled_from(["ok", "fill", "shape", "text", "int", "empty"]))
    if kind == "ok":
        return None  # keep the valid field
    if kind == "fill":
        a = np.full(shape, draw(_values))
        return a
    if kind == "shape":
        dims = draw(st.lists(st.integers(0, 5), min_size=0, max_size=4))
        return np.full(dims, draw(_values))
    if kind == "text":
        return np.full(shape, "x")
    if kind == "int":
        return np.full(shape, draw(st.integers(-2**31, 2**31)), np.int64)
    return np.zeros((0,) + tuple(shape[1:]))


def _is_finite_sequence(seq):
    for name in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "betas", "kp2d", "kp2d_conf"):
        v = getattr(seq, name)
        if v is not None:
            assert np.isfinite(np.asarray(v, np.float64)).all(), name
    assert seq.num_frames >= 4 and 0 < seq.fps <= 1000


def _read_or_input_error(path, **kw):
    from htd_refine.io.readers import read_input

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            seq = read_input(path, **kw)
        except InputError:
            return None
    _is_finite_sequence(seq)
    return seq
