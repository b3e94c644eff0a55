"""Bad input, table-driven: every case of the 255-case sweep's categories (issue 11) through the CLI.

Each case asserts: exit code 2; no traceback; the message names the file (or option) and the
field; nothing written at the output path (no temporary left either); every input file
unchanged; no code executed (a marker file never appears); no NumPy reprs or temporary-file
names in the message. Most run in-process through ``htd_refine.cli.main`` (fast); a few run
as a subprocess for the real exit code. Hypothesis fuzzing of every reader follows: a reader
either returns a finite sequence or raises ``InputError``, never anything else.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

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
    params = {"global_orient": torch.tensor(go, dtype=torch.float32), "body_pose": torch.tensor(bp, dtype=torch.float32),
              "transl": torch.tensor(tr, dtype=torch.float32), "betas": torch.zeros(n, 10)}
    Kf = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]) if K is None else K
    data = {"smpl_params_global": dict(params), "smpl_params_incam": dict(params),
            "K_fullimg": torch.tensor(np.tile(Kf, (n, 1, 1)), dtype=torch.float32), "net_outputs": {"x": torch.zeros(2)}}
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
    hps = {"pred_rotmat": rotmat(np.concatenate([go[:, None], bp.reshape(n, 23, 3)], 1)).astype(np.float32),
           "pred_shape": np.zeros((n, 10), np.float32), "pred_trans": tr[:, None].astype(np.float32), "frame": np.arange(n)}
    hps.update(hps_changes or {})
    np.save(folder / "hps" / "hps_track_0.npy", np.array(hps, dtype=object), allow_pickle=True)
    return folder


def wham_track(n=T):
    go, bp, tr = motion(n)
    pose = np.concatenate([go, bp], 1).astype(np.float32)
    return {"pose": pose, "trans": tr.astype(np.float32), "pose_world": pose.copy(), "trans_world": tr.astype(np.float32),
            "betas": np.zeros((n, 10), np.float32), "frame_ids": np.arange(n)}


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


# Each case: name -> build(tmp, marker) -> (argv, names the message must contain, output path or None).
CASES = {}


def case(name):
    def deco(fn):
        CASES[name] = fn
        return fn
    return deco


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


@case("wham-object-array-inspect")
def _(tmp, m):
    p = _evil_wham(tmp / "w", m)
    return ["inspect", p], [p, "object array"], None


@case("wham-object-array-refine")
def _(tmp, m):
    p = _evil_wham(tmp / "w", m)
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p], tmp / "o.npz"


@case("wham-object-array-export-template")
def _(tmp, m):
    src = write_npz(tmp)
    p = _evil_wham(tmp / "w", m)
    return ["export", src, "--to", "wham", "--template", p, "-o", tmp / "x.pkl"], [p], tmp / "x.pkl"


@case("wham-plain-pickle-global")
def _(tmp, m):
    (tmp / "w").mkdir()
    p = tmp / "w" / "wham_output.pkl"
    p.write_bytes(pickle.dumps({0: {"pose": Marker(m)}}))
    return ["inspect", p], [p, "system"], None


@case("tram-camera-pickle")
def _(tmp, m):
    d = write_tram(tmp / "t")
    np.save(d / "camera.npy", np.array({"world_cam_R": Marker(m)}, dtype=object), allow_pickle=True)
    return ["refine", d, "-o", tmp / "o.npz", *FAST], ["camera.npy", "system"], tmp / "o.npz"


@case("gvhmr-torch-pickle")
def _(tmp, m):
    (tmp / "g").mkdir()
    p = tmp / "g" / "hmr4d_results.pt"
    torch.save({"smpl_params_global": Marker(m)}, p)
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p], tmp / "o.npz"


@case("pva-model-malicious")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    torch.save({"format": Marker(m)}, bad)
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad], tmp / "o.npz"


@case("pva-model-random-bytes")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    bad.write_bytes(os.urandom(300))
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad], tmp / "o.npz"


@case("pva-model-other-torch-file")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "model.pt"
    torch.save({"weights": torch.zeros(3)}, bad)
    return ["refine", src, "-o", tmp / "o.npz", "--pva-model", bad, *FAST], [bad, "PVA-Net"], tmp / "o.npz"


@case("body-model-pickle")
def _(tmp, m):
    src = write_npz(tmp)
    bad = tmp / "SMPL_NEUTRAL.pkl"
    bad.write_bytes(pickle.dumps({"v_template": Marker(m)}, protocol=2))
    return ["refine", src, "-o", tmp / "o.npz", "--body", "smpl", "--body-model", bad, *FAST], [bad], tmp / "o.npz"


@case("cues-object-array")
def _(tmp, m):
    src = write_npz(tmp)
    c = write_cues(tmp, kp2d=np.array([Marker(m)] * 3, dtype=object))
    return ["refine", src, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"], [c, "kp2d"], tmp / "o.npz"


# ---- 2. unreadable WHAM / joblib files ------------------------------------------------
for _name, _bytes in {"empty": b"", "random": os.urandom(200), "truncated-zlib": b"\x78\x9c\x01\x02"}.items():
    def _mk(b):
        def build(tmp, m):
            (tmp / "w").mkdir()
            p = tmp / "w" / "wham_output.pkl"
            p.write_bytes(b)
            return ["inspect", p], [p, "not a readable"], None
        return build
    CASES[f"wham-{_name}"] = _mk(_bytes)


@case("wham-truncated-joblib")
def _(tmp, m):
    p = write_wham(tmp / "w")
    p.write_bytes(p.read_bytes()[:-40])
    return ["inspect", p], [p], None


# ---- 3. what used to give non-finite output (exit 0) ---------------------------------
@case("npz-K-zero")
def _(tmp, m):
    p = write_npz(tmp, K=np.zeros((T, 3, 3)))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "'K'", "focal"], tmp / "o.npz"


@case("gvhmr-K-zero")
def _(tmp, m):
    p = write_gvhmr(tmp / "g", K=np.zeros((3, 3)))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "K_fullimg"], tmp / "o.npz"


@case("npz-body-pose-1e30")
def _(tmp, m):
    p = write_npz(tmp, body_pose=np.full((T, 69), 1e30))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "body_pose"], tmp / "o.npz"


@case("npz-transl-1e300")
def _(tmp, m):
    p = write_npz(tmp, transl=np.full((T, 3), 1e300))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "transl"], tmp / "o.npz"


@case("npz-transl-1e30-not-centimetres")
def _(tmp, m):
    p = write_npz(tmp, transl=np.full((T, 3), 1e30))
    return ["export", p, "--to", "bvh", "-o", tmp / "o.bvh"], [p, "transl", "implausible"], tmp / "o.bvh"


@case("gvhmr-transl-1e30")
def _(tmp, m):
    p = write_gvhmr(tmp / "g", **{"smpl_params_global.transl": torch.full((T, 3), 1e30)})
    return ["inspect", p], [p, "transl"], None


# ---- 4. overwriting ------------------------------------------------------------------
@case("refine-out-is-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", p, *FAST], [p, "-o", "input"], None


@case("refine-report-is-out")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--report", tmp / "o.npz", *FAST], ["--report", "o.npz"], tmp / "o.npz"


@case("refine-report-is-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--report", p, *FAST], ["--report", p], tmp / "o.npz"


@case("refine-out-is-gvhmr-in-folder")
def _(tmp, m):
    g = write_gvhmr(tmp / "g")
    return ["refine", tmp / "g", "-o", g, *FAST], [g, "input"], None


@case("eval-json-is-pred")
def _(tmp, m):
    p, g = write_eval(tmp, "pred.npz"), write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g, "--json", p], ["--json", p], None


@case("export-onto-template")
def _(tmp, m):
    g = write_gvhmr(tmp / "g")
    return ["export", g, "--to", "gvhmr", "--template", g, "-o", g], [g, "input"], None


@case("export-onto-input")
def _(tmp, m):
    p = write_npz(tmp)
    return ["export", p, "--to", "npz", "-o", p], [p, "input"], None


# ---- 5. garbage that used to be accepted ----------------------------------------------
for _fps in ("-30", "0", "nan", "2000"):
    def _mk(fps):
        def build(tmp, m):
            p = write_npz(tmp)
            return ["export", p, "--to", "bvh", "--fps", fps, "-o", tmp / "o.bvh"], ["fps"], tmp / "o.bvh"
        return build
    CASES[f"export-bvh-fps-{_fps}"] = _mk(_fps)

for _fps in (-30.0, 0.0, np.nan, np.inf):
    def _mk(fps):
        def build(tmp, m):
            p = write_npz(tmp, fps=np.float64(fps))
            return ["export", p, "--to", "amass", "-o", tmp / "o_amass.npz"], [p, "fps"], tmp / "o_amass.npz"
        return build
    CASES[f"npz-fps-{_fps}"] = _mk(_fps)


@case("npz-R-twice-rotation")
def _(tmp, m):
    p = write_npz(tmp, R_w2c=np.tile(2 * np.eye(3), (T, 1, 1)))
    return ["inspect", p], [p, "R_w2c", "not a rotation"], None


@case("tram-world-cam-R-3I")
def _(tmp, m):
    d = write_tram(tmp / "t", cam_changes={"world_cam_R": np.tile(3 * np.eye(3), (T, 1, 1)).astype(np.float32)})
    return ["inspect", d], ["camera.npy", "world_cam_R", "not a rotation"], None


@case("tram-pred-rotmat-2I")
def _(tmp, m):
    d = write_tram(tmp / "t", hps_changes={"pred_rotmat": np.tile(2 * np.eye(3), (T, 24, 1, 1)).astype(np.float32)})
    return ["inspect", d], ["hps_track_0.npy", "pred_rotmat", "not a rotation"], None


for _fv_name, _fv in (("empty", np.array([])), ("zero", np.float32(0.0)), ("negative", np.float32(-900.0)),
                      ("text", np.array("900"))):
    def _mk(fv):
        def build(tmp, m):
            d = write_tram(tmp / "t", cam_changes={"img_focal": fv})
            return ["inspect", d], ["camera.npy", "img_focal"], None
        return build
    CASES[f"tram-img-focal-{_fv_name}"] = _mk(_fv)


@case("human3r-cam2world-5I")
def _(tmp, m):
    c = np.eye(4)
    c[:3, :3] *= 5
    d = write_human3r(tmp / "h", frame_changes={2: {"cam2world": c}})
    return ["inspect", d], ["000002.npz", "cam2world", "not a rotation"], None


for _w, _h in (("0", "0"), ("-1920", "1080")):
    def _mk(w, h):
        def build(tmp, m):
            d = write_human3r(tmp / "h")
            return ["inspect", d, "--orig-size", w, h], ["--orig-size", "image_size"], None
        return build
    CASES[f"human3r-orig-size-{_w}x{_h}"] = _mk(_w, _h)


@case("eval-R-all-zero")
def _(tmp, m):
    p, g = write_eval(tmp, "pred.npz", R_w2c=np.zeros((T, 3, 3))), write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g, "--json", tmp / "m.json"], [p, "R_w2c"], tmp / "m.json"


# ---- 6. what used to be a traceback ----------------------------------------------------
for _n in (1, 2, 3):
    def _mk(n):
        def npz(tmp, m):
            p = write_npz(tmp, n=n)
            return ["inspect", p], [p, "global_orient", f"{n} frame"], None

        def gvhmr(tmp, m):
            p = write_gvhmr(tmp / "g", n=n)
            return ["inspect", p], [p, "smpl_params_global", f"{n} frame"], None

        def tram(tmp, m):
            d = write_tram(tmp / "t", n=n)
            return ["inspect", d], ["hps_track_0.npy", "frame", f"{n} frame"], None

        def wham(tmp, m):
            p = write_wham(tmp / "w", n=n)
            return ["inspect", p], [p, "pose_world", f"{n} frame"], None

        def human3r(tmp, m):
            d = write_human3r(tmp / "h", n=n)
            return ["inspect", d], ["smpl", f"{n} frame"], None

        def cues(tmp, m):
            p = write_npz(tmp, n=n + 4)
            c = write_cues(tmp, n=n)
            return ["refine", p, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"], [c], tmp / "o.npz"
        return npz, gvhmr, tram, wham, human3r, cues
    for _fmt, _b in zip(("npz", "gvhmr", "tram", "wham", "human3r", "cues"), _mk(_n)):
        CASES[f"{_fmt}-{_n}-frames"] = _b

_ZERO = np.zeros((T, 3, 3))
_REFL = np.tile(np.diag([1.0, 1.0, -1.0]), (T, 1, 1))
for _kind, _R in (("zero", _ZERO), ("reflection", _REFL)):
    def _mk(R):
        def tram_cam(tmp, m):
            d = write_tram(tmp / "t", cam_changes={"world_cam_R": R.astype(np.float32)})
            return ["inspect", d], ["camera.npy", "world_cam_R"], None

        def tram_pose(tmp, m):
            rm = np.tile(np.eye(3), (T, 24, 1, 1))
            rm[:, 3] = R
            d = write_tram(tmp / "t", hps_changes={"pred_rotmat": rm.astype(np.float32)})
            return ["inspect", d], ["hps_track_0.npy", "pred_rotmat"], None

        def npz(tmp, m):
            p = write_npz(tmp, R_w2c=R)
            return ["inspect", p], [p, "R_w2c"], None

        def human3r(tmp, m):
            c = np.eye(4)
            c[:3, :3] = R[0]
            d = write_human3r(tmp / "h", frame_changes={0: {"cam2world": c}})
            return ["inspect", d], ["000000.npz", "cam2world"], None
        return tram_cam, tram_pose, npz, human3r
    for _where, _b in zip(("tram-camera", "tram-pose", "npz", "human3r"), _mk(_R)):
        CASES[f"{_where}-{_kind}-rotation"] = _b

_BAD_VALUES = {"text": lambda shape: np.full(shape, "0.1"), "bytes": lambda shape: np.full(shape, b"0.1"),
               "object": lambda shape: np.array([{"a": 1}] * int(np.prod(shape)), dtype=object).reshape(shape)}
for _vk, _make in _BAD_VALUES.items():
    for _field, _shape in (("global_orient", (T, 3)), ("transl", (T, 3)), ("fps", ()), ("K", (T, 3, 3)),
                           ("image_size", (2,)), ("family", None)):
        if _field == "family" and _vk == "text":
            continue

        def _mk(field, shape, make):
            def build(tmp, m):
                value = make(shape if shape is not None else ())
                p = tmp / "in.npz"
                f = npz_fields()
                f[field] = value
                np.savez(p, **f) if make is not _BAD_VALUES["object"] else np.savez(p, **f, allow_pickle=True)
                return ["inspect", p], [p, field], None
            return build
        CASES[f"npz-{_field}-{_vk}"] = _mk(_field, _shape, _make)
    for _field, _shape in (("kp2d", (T, 17, 2)), ("vel", (T, 17, 3)), ("fps", ())):
        def _mk(field, shape, make):
            def build(tmp, m):
                src = write_npz(tmp)
                c = write_cues(tmp, **{field: make(shape)})
                return ["refine", src, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"], [c, field], tmp / "o.npz"
            return build
        CASES[f"cues-{_field}-{_vk}"] = _mk(_field, _shape, _make)
    for _field, _shape in (("kp2d", (T, 17, 3)), ("K", (3, 3)), ("fps", ())):
        def _mk(field, shape, make):
            def build(tmp, m):
                k = write_keypoints(tmp, **{field: make(shape)})
                return ["predict-pva", k, "-o", tmp / "c.npz"], [k, field], tmp / "c.npz"
            return build
        CASES[f"predict-pva-{_field}-{_vk}"] = _mk(_field, _shape, _make)
    for _field, _shape in (("smpl_params_global.transl", (T, 3)),):
        def _mk(field, shape, make):
            def build(tmp, m):
                v = make(shape).tolist() if make is not _BAD_VALUES["object"] else make(shape)
                p = write_gvhmr(tmp / "g", **{field: v})
                return ["inspect", p], [p, field], None
            return build
        CASES[f"gvhmr-{_field}-{_vk}"] = _mk(_field, _shape, _make)


@case("eval-empty-pred")
def _(tmp, m):
    p = tmp / "pred.npz"
    p.write_bytes(b"")
    g = write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g], [p], None


@case("eval-pred-object-array")
def _(tmp, m):
    g = write_eval(tmp, "gt.npz")
    p = tmp / "pred.npz"
    np.savez(p, joints_world=np.array([Marker(m)] * 3, dtype=object), allow_pickle=True)
    return ["eval", "--pred", p, "--gt", g], [p], None


@case("export-family-mismatch-gvhmr")
def _(tmp, m):
    p = write_npz(tmp)  # an SMPL sequence cannot become GVHMR's SMPL-X file
    return ["export", p, "--to", "gvhmr", "-o", tmp / "o.pt"], [p, "family"], tmp / "o.pt"


@case("export-family-mismatch-wham")
def _(tmp, m):
    f = npz_fields(family="smplx")
    p = tmp / "in.npz"
    np.savez(p, **f)
    return ["export", p, "--to", "wham", "-o", tmp / "o.pkl"], [p, "body_pose"], tmp / "o.pkl"


@case("export-template-length-mismatch")
def _(tmp, m):
    f = npz_fields(n=T, family="smplx")
    p = tmp / "in.npz"
    np.savez(p, **f)
    g = write_gvhmr(tmp / "g", n=T + 3)
    return ["export", p, "--to", "gvhmr", "--template", g, "-o", tmp / "o.pt"], [g, "smpl_params_global.transl"], tmp / "o.pt"


@case("refine-out-is-folder")
def _(tmp, m):
    p = write_npz(tmp)
    (tmp / "outdir").mkdir()
    return ["refine", p, "-o", tmp / "outdir", *FAST], ["-o", "outdir", "folder"], None


@case("refine-out-under-a-file")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", p / "o.npz", *FAST], ["-o", "is a file"], None


@case("refine-out-unwritable")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", "/proc/htd_refine_test/o.npz", *FAST], ["-o", "/proc", "not writable"], None


@case("refine-device-cudaX")
def _(tmp, m):
    p = write_npz(tmp)
    return ["refine", p, "-o", tmp / "o.npz", "--device", "cudaX", *FAST], ["--device", "cudaX"], tmp / "o.npz"


@case("export-bvh-unwritable")
def _(tmp, m):
    p = write_npz(tmp)
    return ["export", p, "--to", "bvh", "-o", "/proc/htd_refine_test.bvh"], ["-o", "/proc"], None


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    marker = tmp_path / "pwned"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        argv, names, out = CASES[name](tmp_path, marker)
    check_refused(argv, capsys, tmp_path, names, out=out, marker=marker)


# ---------------------------------------------------------------------------------------
# Accepted with a note (not errors): units repaired by the one centimetre rule
# ---------------------------------------------------------------------------------------
def test_centimetres_in_generic_npz_detected(tmp_path):
    from htd_refine.io.readers import read_input

    f = npz_fields()
    p = write_npz(tmp_path, transl=f["transl"] * 100)
    with pytest.warns(UserWarning, match="centimetres"):
        seq = read_input(p)
    np.testing.assert_allclose(seq.transl, f["transl"], rtol=1e-5)
    # a good input is left alone
    seq = read_input(write_npz(tmp_path, name="ok.npz"))
    np.testing.assert_allclose(seq.transl, f["transl"], rtol=1e-6)
    assert not any("centimetres" in n for n in seq.meta["notes"])


def test_eval_predictions_in_centimetres(tmp_path, capsys):
    import json

    g = write_eval(tmp_path, "gt.npz")  # a person about 3.2 m from the world origin
    gt = np.load(g)["joints_world"]
    p = write_eval(tmp_path, "pred.npz", joints_world=gt * 100)  # the same motion in centimetres
    rc, err = run_main(["eval", "--pred", p, "--gt", g, "--json", tmp_path / "m.json"], capsys)
    assert rc == 0 and "centimetres" in err and "pred file" in err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["w_mpjpe"] < 1e-3 and m["pa_mpjpe"] < 1e-3  # identical once converted
    rc, err = run_main(["eval", "--pred", g, "--gt", g, "--json", tmp_path / "m2.json"], capsys)
    assert rc == 0 and "centimetres" not in err  # metres are left alone


# ---------------------------------------------------------------------------------------
# Outputs: mode kept, stale temporaries cleaned, nothing non-finite written
# ---------------------------------------------------------------------------------------
def test_export_keeps_mode_and_cleans_stale_temporaries(tmp_path, capsys):
    p = write_npz(tmp_path)
    out = tmp_path / "o.bvh"
    out.write_text("old")
    os.chmod(out, 0o640)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".o.bvh.htd-{dead.pid}-0123abcd.bvh"
    stale.write_text("left by a killed writer")
    live = tmp_path / f".o.bvh.htd-{os.getpid()}-0123abce.bvh"  # a writer of this process: kept
    live.write_text("in progress")
    rc, err = run_main(["export", p, "--to", "bvh", "-o", out], capsys)
    assert rc == 0, err
    assert out.read_text().startswith("HIERARCHY")
    assert (out.stat().st_mode & 0o777) == 0o640
    assert not stale.exists() and live.exists()
    new = tmp_path / "new.bvh"
    rc, err = run_main(["export", p, "--to", "bvh", "-o", new], capsys)
    mask = os.umask(0)
    os.umask(mask)
    assert (new.stat().st_mode & 0o777) == 0o666 & ~mask


def test_write_error_names_the_output_not_the_temporary(tmp_path):
    from htd_refine.core.errors import OutputError
    from htd_refine.io.atomic import save_text

    target = tmp_path / "x.txt"
    with pytest.raises(OutputError) as e:
        from htd_refine.io.atomic import atomic_path

        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise OSError(28, "No space left on device")
    assert str(target) in str(e.value) and ".htd-" not in str(e.value)
    assert list(tmp_path.iterdir()) == []
    save_text(target, "ok")
    assert target.read_text() == "ok"


def test_non_finite_results_never_written(tmp_path):
    from htd_refine.core.errors import OutputError
    from htd_refine.io.readers import read_input
    from htd_refine.io.validate import check_finite_output
    from htd_refine.io.writers import write_output

    seq = read_input(write_npz(tmp_path))
    seq.transl = seq.transl.copy()
    seq.transl[3, 1] = np.nan
    for to, name in (("bvh", "o.bvh"), ("amass", "o_amass.npz"), ("npz", "o.npz")):
        with pytest.raises(OutputError, match="transl"):
            write_output(tmp_path / name, seq, to=to)
        assert not (tmp_path / name).exists()
    with pytest.raises(OutputError, match=r"'joints_world' at indices \[2\]"):
        check_finite_output(tmp_path / "o.npz", "refined motion", joints_world=torch.tensor([[0.0]] * 2 + [[float("inf")]]))


def test_debug_flag_shows_the_traceback(tmp_path, capsys):
    p = write_npz(tmp_path, R_w2c=np.zeros((T, 3, 3)))
    rc, err = run_main(["--debug", "inspect", p], capsys)
    assert rc == 2 and "Traceback" in err and "R_w2c" in err
    rc, err = run_main(["inspect", p], capsys)
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_exit_code_in_a_subprocess(tmp_path):
    """The real process: exit code 2, one line, no traceback, nothing changed, no code run."""
    p = write_npz(tmp_path)
    marker = tmp_path / "pwned"
    evil = _evil_wham(tmp_path / "w", marker)
    before = snapshot(tmp_path)
    # one process (imports take seconds on a loaded machine): the evil WHAM file first, then -o = input
    code = ("import sys\n"
            "from htd_refine.cli import main\n"
            "rc = main(['inspect', sys.argv[1]])\n"
            "assert rc == 2, rc\n"
            "sys.exit(main(['refine', sys.argv[2], '-o', sys.argv[2]]))\n")
    r = subprocess.run([sys.executable, "-c", code, str(evil), str(p)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 2, r.stderr
    assert "object array" in r.stderr and "is an input" in r.stderr
    assert snapshot(tmp_path) == before and not marker.exists()


# ---------------------------------------------------------------------------------------
# Property-based fuzzing of every reader: InputError or a finite sequence, nothing else
# ---------------------------------------------------------------------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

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


_NPZ_SHAPES = {k: np.shape(v) for k, v in npz_fields().items() if k not in ("family",)}


@FUZZ
@given(fields=st.fixed_dictionaries({k: _array(s) for k, s in _NPZ_SHAPES.items()}))
def test_fuzz_npz_reader(tmp_path_factory, fields):
    d = tmp_path_factory.mktemp("fz")
    f = npz_fields()
    f.update({k: v for k, v in fields.items() if v is not None})
    np.savez(d / "in.npz", **f)
    _read_or_input_error(d / "in.npz", format="npz")


@FUZZ
@given(field=st.sampled_from(["global_orient", "body_pose", "transl", "betas"]), sect=st.sampled_from(
    ["smpl_params_global", "smpl_params_incam"]), value=_array((T, 3)), K=_array((T, 3, 3)))
def test_fuzz_gvhmr_reader(tmp_path_factory, field, sect, value, K):
    d = tmp_path_factory.mktemp("fz")
    ch = {} if value is None else {f"{sect}.{field}": torch.from_numpy(value) if value.dtype.kind in "fi" else value.tolist()}
    if K is not None:
        ch["K_fullimg"] = torch.from_numpy(K) if K.dtype.kind in "fi" else K.tolist()
    write_gvhmr(d, **ch)
    _read_or_input_error(d / "hmr4d_results.pt")


@FUZZ
@given(cam_R=_array((T, 3, 3)), cam_T=_array((T, 3)), focal=_array(()), rot=_array((T, 24, 3, 3)),
       trans=_array((T, 1, 3)), frame=_array((T,)))
def test_fuzz_tram_reader(tmp_path_factory, cam_R, cam_T, focal, rot, trans, frame):
    d = tmp_path_factory.mktemp("fz")
    cam = {k: v for k, v in (("world_cam_R", cam_R), ("world_cam_T", cam_T), ("img_focal", focal)) if v is not None}
    hps = {k: v for k, v in (("pred_rotmat", rot), ("pred_trans", trans), ("frame", frame)) if v is not None}
    write_tram(d, cam_changes=cam, hps_changes=hps)
    _read_or_input_error(d)


@FUZZ
@given(pose=_array((T, 72)), trans=_array((T, 3)), pose_w=_array((T, 72)), frames=_array((T,)),
       cut=st.one_of(st.none(), st.integers(0, 2000)), flip=st.one_of(st.none(), st.integers(0, 2000)))
def test_fuzz_wham_reader(tmp_path_factory, pose, trans, pose_w, frames, cut, flip):
    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("pose", pose), ("trans", trans), ("pose_world", pose_w), ("frame_ids", frames)) if v is not None}
    p = write_wham(d, **ch)
    data = bytearray(p.read_bytes())
    if flip is not None and flip < len(data):
        data[flip] ^= 0xFF
    if cut is not None:
        data = data[:cut]
    p.write_bytes(bytes(data))
    _read_or_input_error(p)


@FUZZ
@given(frame=st.integers(0, T - 1), rv=_array((1, 53, 3)), tr=_array((1, 3)), c2w=_array((4, 4)), K=_array((3, 3)))
def test_fuzz_human3r_reader(tmp_path_factory, frame, rv, tr, c2w, K):
    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("rotvec", rv), ("transl", tr), ("cam2world", c2w), ("intrinsics", K)) if v is not None}
    write_human3r(d, frame_changes={frame: ch})
    _read_or_input_error(d)


@FUZZ
@given(kp=_array((T, 17, 2)), conf=_array((T, 17)), vel=_array((T, 17, 3)), fps=_array(()))
def test_fuzz_cue_loader(tmp_path_factory, kp, conf, vel, fps):
    from htd_refine.cues.cues import load_cues_npz

    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("kp2d", kp), ("kp2d_conf", conf), ("vel", vel), ("fps", fps)) if v is not None}
    p = write_cues(d, **ch)
    try:
        c = load_cues_npz(p)
    except InputError:
        return
    for name in ("kp2d", "kp2d_conf", "vel", "acc"):
        v = getattr(c, name)
        if v is not None:
            assert np.isfinite(np.asarray(v)[1:-1]).all()


@FUZZ
@given(data=st.binary(max_size=400), fmt=st.sampled_from(["wham", "npz", "gvhmr", "tram"]))
def test_fuzz_random_bytes_every_reader(tmp_path_factory, data, fmt):
    d = tmp_path_factory.mktemp("fz")
    name = {"wham": "wham_output.pkl", "npz": "in.npz", "gvhmr": "hmr4d_results.pt", "tram": "camera.npy"}[fmt]
    if fmt == "tram":
        write_tram(d)
        (d / "hps" / "hps_track_0.npy").write_bytes(data)
    (d / name).write_bytes(data)
    _read_or_input_error(d if fmt == "tram" else d / name, format=fmt)


def test_fuzz_helpers_are_not_vacuous(tmp_path):
    """The valid base files read (so fuzzing perturbs something that works)."""
    assert _read_or_input_error(write_npz(tmp_path)) is not None
    assert _read_or_input_error(write_gvhmr(tmp_path / "g")) is not None
    assert _read_or_input_error(write_tram(tmp_path / "t")) is not None
    assert _read_or_input_error(write_wham(tmp_path / "w")) is not None
    assert _read_or_input_error(write_human3r(tmp_path / "h")) is not None


def test_sigkill_mid_write_keeps_the_old_output_and_the_next_write_cleans_up(tmp_path):
    import signal
    import time

    out = tmp_path / "o.txt"
    out.write_text("previous")
    code = ("import sys, time\n"
            "from htd_refine.io.atomic import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_text('half')\n"
            "    print('writing', flush=True)\n"
            "    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    left = [f for f in tmp_path.iterdir() if f.name.startswith(".o.txt.htd-")]
    assert len(left) == 1 and out.read_text() == "previous"  # the old output is intact
    time.sleep(0.05)
    from htd_refine.io.atomic import save_text

    save_text(out, "new")
    assert out.read_text() == "new" and sorted(f.name for f in tmp_path.iterdir()) == ["o.txt"]


@pytest.mark.parametrize("bad", [np.float64(3), "abc", np.array(["a", "b"]), None, {"x": 1}, [1, 2, "a"]])
def test_garbled_second_track_does_not_block_the_good_one(tmp_path, bad):
    from htd_refine.io.readers import read_input

    w = tmp_path / "w"
    w.mkdir()
    good = wham_track()
    (w / "wham_output.pkl").write_bytes(pickle.dumps({0: good, 1: dict(good, frame_ids=bad)}))
    d = write_tram(tmp_path / "t")
    np.save(d / "hps" / "hps_track_1.npy", np.array({"frame": bad}, dtype=object), allow_pickle=True)
    for src in (w / "wham_output.pkl", d):
        assert _read_or_input_error(src).meta["track"] == 0
        with pytest.raises(InputError):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_input(src, track=1)


@FUZZ
@given(joints=_array((T, 24, 3)), R=_array((T, 3, 3)), t=_array((T, 3)), fps=_array(()))
def test_fuzz_eval_loader(tmp_path_factory, joints, R, t, fps):
    from htd_refine.commands.eval import EvalInputError, _load

    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("joints_world", joints), ("R_w2c", R), ("t_w2c", t), ("fps", fps)) if v is not None}
    p = write_eval(d, "pred.npz", **ch)
    try:
        out = _load(p, "pred")
    except EvalInputError:
        return
    for k, v in out.items():
        assert np.isfinite(np.asarray(v)).all(), k
    assert out["joints_world"].shape[0] >= 4
