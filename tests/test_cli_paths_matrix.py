"""The documented paths with their default options, combined as a user combines them (issue 24).

Synthetic inputs (always run, no ../shared): the demo's own files (``htd-refine demo --frames 60``:
a TRAM-like init.npz with 2D keypoints, its cues.npz and gt.npz), a GVHMR-format folder written from
that init by ``export --to gvhmr`` (SMPL-X betas the open body cannot use, ViTPose-style keypoints
beside it), a two-person TRAM folder, and a video with nobody in it. Real inputs (skip without
../shared): the GVHMR demo outputs. Each case exits 0 with finite outputs, or gives the documented
one-line error (exit 2, naming the file) and writes nothing. Round 5 added the options that came since: a bad
value of each (refine and batch: exit 2 naming the flag), ``--height`` with ``--stream`` / ``batch`` / ``--track
all`` then export and inspect, and ``--ground y=H`` reaching the shape estimate's floor evidence.
"""
from __future__ import annotations

import importlib.util
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from htd_refine.cli import main
from htd_refine.data import data_dir

REAL = data_dir() / "hmr_outputs" / "gvhmr_demo1"
HAS_MP = importlib.util.find_spec("mediapipe") is not None
needs_real = pytest.mark.skipif(not (REAL / "hmr4d_results.pt").is_file(),
                                reason=f"needs the real GVHMR demo output {REAL}/hmr4d_results.pt "
                                       "(../shared/data, or set HTD_REFINE_DATA)")


def run(argv, capsys):
    """main(argv) -> (exit code, stdout, stderr, warnings raised)."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        rc = main([str(a) for a in argv])
    o = capsys.readouterr()
    return rc, o.out, o.err, [str(x.message) for x in w]


def finite_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    for k, v in d.items():
        if v.dtype.kind == "f":
            assert np.isfinite(v).all(), (path, k)
    return d


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        d = tmp_path_factory.mktemp("demo")
        assert main(["demo", "--out", str(d), "--frames", "60", "--no-render"]) == 0
    finally:
        torch.set_num_threads(n)
    return d


GVHMR_BETAS = np.array([0.8, -0.5, 1.0, -1.0, 0, -0.5, 0, -0.4, 0, 0], np.float32)  # a GVHMR subject's SMPL-X shape


def _gvhmr_from_demo(demo, d: Path, size: float = 1.0) -> Path:
    """A GVHMR output written from the demo's init: hmr4d_results.pt (SMPL-X betas, 10) + preprocess_vitpose.pt,
    whose keypoints are those of a subject ``size`` times the demo's (scaled about each frame's centroid)."""
    from htd_refine.io.npz import load_sequence_npz
    from htd_refine.io.writers import write_gvhmr

    d.mkdir(parents=True, exist_ok=True)
    seq = load_sequence_npz(demo / "init.npz")
    write_gvhmr(d / "hmr4d_results.pt", seq.replace(betas=GVHMR_BETAS))
    c = seq.kp2d.mean(1, keepdims=True)
    kp = np.concatenate([c + size * (seq.kp2d - c), seq.kp2d_conf[..., None]], -1).astype(np.float32)
    torch.save(torch.from_numpy(kp), d / "preprocess_vitpose.pt")
    return d


@pytest.fixture(scope="module")
def gvhmr_folder(demo, tmp_path_factory):
    """The demo's (mean-shaped) subject as a GVHMR output."""
    return _gvhmr_from_demo(demo, tmp_path_factory.mktemp("gvhmr") / "mean")


@pytest.fixture(scope="module")
def gvhmr_tall(demo, tmp_path_factory):
    """A subject 1.12 times the mean size as a GVHMR output (its keypoints spread 1.12 times wider)."""
    return _gvhmr_from_demo(demo, tmp_path_factory.mktemp("gvhmr") / "tall", 1.12)


def _blank_video(p: Path, n: int) -> Path:
    av = pytest.importorskip("av", reason="needs PyAV (a dependency) to write the test video")
    c = av.open(str(p), "w")
    s = c.add_stream("libx264", rate=30)
    s.width, s.height, s.pix_fmt = 320, 240, "yuv420p"
    for i in range(n):
        for pk in s.encode(av.VideoFrame.from_ndarray(np.full((240, 320, 3), 80 + i, np.uint8), format="rgb24")):
            c.mux(pk)
    for pk in s.encode():
        c.mux(pk)
    c.close()
    return p


@pytest.fixture(scope="module")
def nobody_video(tmp_path_factory):
    return _blank_video(tmp_path_factory.mktemp("video") / "nobody.mp4", 64)


def _without_keypoints(demo, path):
    with np.load(demo / "init.npz") as z:
        np.savez(path, **{k: z[k] for k in z.files if not k.startswith("kp2d")})
    return path


def _refined(capsys, src, out, *extra):
    rc, so, se, w = run(["refine", src, "-o", out, "--quiet", *extra], capsys)
    assert rc == 0, se
    return so, se, w, finite_npz(out)


# -- refine, one person, default options and each --cues mode, offline and streamed --------------------------
@pytest.mark.parametrize("stream", [False, True], ids=["offline", "stream"])
@pytest.mark.parametrize("cues", [None, "pva", "none", "file"])
def test_refine_each_cue_mode_offline_and_streamed(demo, tmp_path, capsys, cues, stream):
    extra = [] if cues is None else ["--cues", str(demo / "cues.npz") if cues == "file" else cues]
    if stream:
        extra += ["--stream", "--latency", "0.5", "--report", tmp_path / "r.json"]
    so, _, _, z = _refined(capsys, demo / "init.npz", tmp_path / "o.npz", *extra)
    assert z["joints_world"].shape == (60, 24, 3)
    assert f"cues: {'pva' if cues in (None, 'pva') else cues}" in so
    if stream:
        rep = json.loads((tmp_path / "r.json").read_text())
        assert rep["solver"]["latency_frames"] == 15 and rep["frames"] == 60


def test_gvhmr_input_gets_its_shape_estimated_in_one_line_and_streams(gvhmr_tall, gvhmr_folder, tmp_path, capsys):
    so, se, w, z = _refined(capsys, gvhmr_folder / "hmr4d_results.pt", tmp_path / "m.npz")
    line = [s for s in so.splitlines() if s.startswith("shape:")]  # a mean-sized subject keeps the mean shape
    assert len(line) == 1 and "mean shape" in line[0] and "dead band" in line[0] and "betas" not in z
    assert not any("shape coefficients" in m for m in w) and "UserWarning" not in se
    for extra in ([], ["--stream"]):
        so, se, w, z = _refined(capsys, gvhmr_tall / "hmr4d_results.pt", tmp_path / "o.npz", *extra)
        assert not any("shape coefficients" in m for m in w) and "UserWarning" not in se
        line = [s for s in so.splitlines() if s.startswith("shape:")]
        assert (
            len(line) == 1 and "10 SMPLX shape coefficients" in line[0] and "estimated from the 2D keypoints" in line[0]
        )
        factor = float(line[0].split("bone lengths x")[1].split()[0])
        assert 1.07 < factor < 1.17, line  # the subject is 1.12 times the mean size
        assert z["betas"].shape == (6,) and str(z["shape_source"]) == "estimated from 2D keypoints"
        assert "cues: pva" in so
        # the input's own SMPL-X coefficients travel on to GVHMR-format exports
        np.testing.assert_allclose(z["source_betas"], GVHMR_BETAS)
        rc, _, se, _ = run(["export", tmp_path / "o.npz", "--to", "gvhmr", "-o", tmp_path / "g.pt"], capsys)
        assert rc == 0, se
        b = torch.load(tmp_path / "g.pt", weights_only=True)["smpl_params_global"]["betas"]
        assert b.shape[-1] == 10 and np.allclose(b[0].numpy(), GVHMR_BETAS)


def test_inspect_agrees_with_the_files_camera_source(gvhmr_folder, tmp_path, capsys):
    _refined(capsys, gvhmr_folder / "hmr4d_results.pt", tmp_path / "o.npz")
    with np.load(tmp_path / "o.npz") as z:
        recorded = str(z["camera_source"])
    assert recorded == "from roots"
    rc, so, _, _ = run(["inspect", tmp_path / "o.npz"], capsys)
    assert rc == 0
    line = [s for s in so.splitlines() if "camera source:" in s][0]
    assert line.split("camera source:")[1].split("(")[0].strip() == recorded


def test_exports_and_eval_of_a_refined_file(demo, gvhmr_folder, tmp_path, capsys):
    _refined(capsys, demo / "init.npz", tmp_path / "o.npz")
    for to, name in (("bvh", "o.bvh"), ("amass", "a.npz"), ("gvhmr", "g.pt")):
        rc, _, se, _ = run(["export", tmp_path / "o.npz", "--to", to, "-o", tmp_path / name], capsys)
        assert rc == 0 and (tmp_path / name).stat().st_size > 0, (to, se)
    # the demo is SMPL-X (63 pose values): WHAM's SMPL layout is the documented clear error
    rc, _, se, _ = run(["export", tmp_path / "o.npz", "--to", "wham", "-o", tmp_path / "w.pkl"], capsys)
    assert rc == 2 and "WHAM files hold SMPL parameters" in se and not (tmp_path / "w.pkl").exists()
    rc, _, se, _ = run(["export", tmp_path / "o.npz", "--to", "gvhmr", "--template", gvhmr_folder / "hmr4d_results.pt",
                        "-o", tmp_path / "t" / "hmr4d_results.pt"], capsys)
    assert rc == 0, se
    rc, so, se, _ = run(["eval", "--pred", tmp_path / "o.npz", "--gt", demo / "gt.npz"], capsys)
    assert rc == 0 and "wa_mpjpe" in so.lower().replace("-", "_"), se


def test_batch_with_stream(demo, tmp_path, capsys):
    a, b = tmp_path / "in" / "a.npz", tmp_path / "in" / "b.npz"
    a.parent.mkdir()
    shutil.copy(demo / "init.npz", a)
    shutil.copy(demo / "init.npz", b)
    rc, so, se, _ = run(["batch", a, b, "-o", tmp_path / "out", "--stream", "--latency", "0.5", "--quiet"], capsys)
    assert rc == 0, se
    for n in ("a", "b"):
        assert finite_npz(tmp_path / "out" / f"{n}.npz")["joints_world"].shape[0] == 60


# -- the options added since the matrix was written: --height, --ground, --cue-gate, --contact-energy ----------
BAD_VALUES = [
    (["--height", "5"], "--height"),
    (["--height", "abc"], "--height"),
    (["--ground", "y=abc"], "--ground"),
    (["--ground", "floor"], "--ground"),
    (["--cue-gate", "bogus"], "--cue-gate"),
    (["--cues", "bogus"], "--cues"),
    (["--stream", "--latency", "0"], "--latency"),
    (["--window", "bogus"], "--window"),
    (["--track", "bogus"], "--track"),
    (["--camera-smoothing", "-3"], "--camera-smoothing"),
    (["--contact-energy", "--solver", "adam"], "--contact-energy"),
]


def run_exit(argv, capsys):
    """run(), with argparse's SystemExit taken as the exit code."""
    try:
        return run(argv, capsys)
    except SystemExit as e:
        o = capsys.readouterr()
        return e.code, o.out, o.err, []


@pytest.mark.parametrize("command", ["refine", "batch"])
@pytest.mark.parametrize("extra,flag", BAD_VALUES, ids=[" ".join(e) for e, _ in BAD_VALUES])
def test_a_bad_value_of_an_option_is_exit_2_naming_the_flag(demo, tmp_path, capsys, command, extra, flag):
    """refine and batch alike: exit 2, the last line names the flag, no traceback, nothing written (batch: no
    manifest either, the command line is wrong for every item)."""
    out = tmp_path / ("o.npz" if command == "refine" else "out")
    rc, _, se, _ = run_exit([command, demo / "init.npz", "-o", out, "--quiet", *extra], capsys)
    assert rc == 2, (extra, se)
    last = se.strip().splitlines()[-1]
    assert flag in last and "Traceback" not in se, se
    assert not out.exists()


def test_height_with_stream_batch_and_track_all_then_export_and_inspect(demo, two_people, tmp_path, capsys):
    """--height H with --stream, in a batch and with --track all: the stature is the given one, the file records
    it, inspect says it, and the output exports (BVH, GLB)."""
    so, _, _, z = _refined(capsys, demo / "init.npz", tmp_path / "h.npz", "--height", "1.62", "--stream", "--latency",
                           "0.5")
    assert [s for s in so.splitlines() if s.startswith("shape: stature fixed to the given height 1.620 m")]
    assert float(z["height_m"]) == pytest.approx(1.62) and z["betas"].shape == (6,)
    rc, so, _, _ = run(["inspect", tmp_path / "h.npz"], capsys)
    assert rc == 0 and "body shape: stature from the given height 1.620 m" in so, so
    for to, name in (("bvh", "h.bvh"), ("glb", "h.glb")):
        rc, _, se, _ = run(["export", tmp_path / "h.npz", "--to", to, "-o", tmp_path / name], capsys)
        assert rc == 0 and (tmp_path / name).stat().st_size > 1000, (to, se)
    src = tmp_path / "in" / "a.npz"
    src.parent.mkdir()
    shutil.copy(demo / "init.npz", src)
    rc, _, se, _ = run(["batch", src, "-o", tmp_path / "b", "--height", "1.62", "--quiet"], capsys)
    assert rc == 0, se
    assert float(finite_npz(tmp_path / "b" / "a.npz")["height_m"]) == pytest.approx(1.62)
    rc, so, se, _ = run(["refine", two_people, "--track", "all", "--height", "1.62", "-o", tmp_path / "p.npz",
                         "--quiet"], capsys)
    assert rc == 0, se
    z = finite_npz(tmp_path / "p.npz")
    assert [float(z[f"person{k}.height_m"]) for k in (0, 1)] == [pytest.approx(1.62)] * 2, list(z)
    assert all(f"person{k}.ground_method" in z for k in (0, 1)) and "shape_source" in z  # as one person's file


def test_a_given_ground_brings_the_floor_evidence_to_the_shape(demo, tmp_path, capsys):
    """--ground y=H with a given camera (the demo's, TRAM-like) and coefficients the body cannot use: the shape
    estimate takes the floor evidence (the report's shape.floor says what it did); without --ground it does not."""
    with np.load(demo / "init.npz") as z:
        np.savez(tmp_path / "b.npz", **{k: z[k] for k in z.files if k != "betas"}, betas=np.zeros(10, np.float32))
    floors = {}
    for extra in ([], ["--ground", "y=0"]):
        _refined(capsys, tmp_path / "b.npz", tmp_path / "o.npz", "--report", tmp_path / "r.json", *extra)
        floors[bool(extra)] = json.loads((tmp_path / "r.json").read_text())["shape"].get("floor", "")
    assert floors[False] == "" and floors[True], floors


# -- --track all with render / view / export ------------------------------------------------------------
@pytest.fixture(scope="module")
def two_people(demo, tmp_path_factory):
    from htd_refine.io.npz import load_sequence_npz
    from tests.helpers.multi import _write_tram

    d = tmp_path_factory.mktemp("people") / "tram"
    A = load_sequence_npz(demo / "init.npz")
    A = A.replace(meta={**A.meta, "frames": np.arange(60)})
    sl = slice(20, 60)
    B = A.replace(
        **{k: np.asarray(getattr(A, k))[sl] for k in ("global_orient", "body_pose", "R_w2c", "t_w2c")},
        transl=(A.transl[sl] + np.array([1.0, 0, 0], np.float32)),
        K=np.asarray(A.K)[sl] if np.ndim(A.K) == 3 else A.K,
        kp2d=None,
        kp2d_conf=None,
        meta={**A.meta, "frames": np.arange(20, 60)},
    )
    _write_tram(d, [A.replace(kp2d=None, kp2d_conf=None), B])
    return d


def test_track_all_then_render_view_export(two_people, tmp_path, capsys):
    pytest.importorskip("av", reason="render needs PyAV")
    out = tmp_path / "people.npz"
    rc, so, se, _ = run(["refine", two_people, "--track", "all", "-o", out, "--quiet"], capsys)
    assert rc == 0, se
    assert "2 people" in so
    rc, _, se, _ = run(["render", out, "--input", two_people, "-o", tmp_path / "r.mp4", "--scale", "0.25", "--quiet",
                        "--preset", "ultrafast"], capsys)
    assert rc == 0 and (tmp_path / "r.mp4").stat().st_size > 1000, se
    rc, _, se, _ = run(["view", out, "--input", two_people, "-o", tmp_path / "v.html"], capsys)
    assert rc == 0 and (tmp_path / "v.html").stat().st_size > 1000, se
    rc, _, se, _ = run(["export", out, "--to", "bvh", "-o", tmp_path / "x.bvh"], capsys)
    assert rc == 0 and (tmp_path / "x_track0.bvh").is_file() and (tmp_path / "x_track1.bvh").is_file(), se
    rc, _, se, _ = run(["refine", two_people, "--track", "all", "--stream", "-o", tmp_path / "s.npz"], capsys)
    assert rc == 2 and "--stream refines one track" in se and not (tmp_path / "s.npz").exists()


# -- documented clear errors --------------------------------------------------------------------------
@pytest.mark.skipif(not HAS_MP, reason="needs mediapipe (pip install -e '.[keypoints]')")
def test_nobody_in_the_video_is_exit_2_naming_it(demo, nobody_video, tmp_path, capsys):
    rc, _, se, _ = run(["keypoints", nobody_video, "-o", tmp_path / "kp.npz", "--no-cache", "--quiet"], capsys)
    assert rc == 2 and str(nobody_video) in se and "no person" in se and not (tmp_path / "kp.npz").exists()
    assert "XNNPACK" not in se and "absl" not in se
    # an input without keypoints refined against that video: the same error, for offline and streamed refinement
    _without_keypoints(demo, tmp_path / "nokp.npz")
    for extra in ([], ["--stream"]):
        rc, _, se, _ = run(
            ["refine", tmp_path / "nokp.npz", "--video", nobody_video, "-o", tmp_path / "o.npz", "--quiet", *extra],
            capsys,
        )
        assert rc == 2 and str(nobody_video) in se and "no person" in se and not (tmp_path / "o.npz").exists()
        assert "pass --video" not in se


def test_video_shorter_than_the_motion_and_unreadable_video_are_clean_errors(demo, tmp_path, capsys):
    nokp = _without_keypoints(demo, tmp_path / "nokp.npz")
    short = _blank_video(tmp_path / "short.mp4", 20)
    out = tmp_path / "o.npz"
    rc, _, se, _ = run(["refine", nokp, "--video", short, "-o", out, "--quiet"], capsys)
    assert rc == 2 and "short.mp4" in se and "20 frames" in se and "Traceback" not in se
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00" * 1000)
    rc, _, se, _ = run(["refine", demo / "init.npz", "--keypoints-from", "video", "--video", bad, "-o", out, "--quiet"],
                       capsys)
    assert rc == 2 and "bad.mp4" in se and "Traceback" not in se
    assert not out.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_device_cuda_on_a_cpu_torch_says_what_to_do(demo, tmp_path, capsys):
    rc, _, se, _ = run(["refine", demo / "init.npz", "-o", tmp_path / "o.npz", "--device", "cuda"], capsys)
    assert rc == 2 and "--device cpu" in se and len(se.strip().splitlines()) == 1


# -- the real GVHMR demo ---------------------------------------------------------------------------------
@needs_real
def test_real_gvhmr_default_paths(tmp_path, capsys):
    """The new user's commands on a real GVHMR output: default, --stream, --stream --cues none, --track all,
    --stream with keypoints from --video; inspect, view and export of the result."""
    cases = [[], ["--stream"], ["--stream", "--cues", "none"], ["--track", "all"]]
    if HAS_MP:  # --stream with keypoints from the video (BlazePose; cached after the first run)
        cases.append(["--stream", "--video", "auto", "--keypoints-from", "video"])
    for extra in cases:
        so, se, w, z = _refined(capsys, REAL / "hmr4d_results.pt", tmp_path / "o.npz", *extra)
        assert not any("shape coefficients" in m for m in w) and "UserWarning" not in se, extra
        assert len([s for s in so.splitlines() if "shape: " in s]) == 1, extra  # one line, whichever way it went
        key = "joints_world" if "joints_world" in z else "person0.joints_world"
        assert z[key].shape[0] == 132, extra
    # then inspect, view and export the (default) refined file
    _refined(capsys, REAL / "hmr4d_results.pt", tmp_path / "o.npz")
    rc, so, _, _ = run(["inspect", tmp_path / "o.npz"], capsys)
    assert rc == 0 and "camera source: from roots" in so
    rc, _, se, _ = run(
        ["view", tmp_path / "o.npz", "--input", REAL / "hmr4d_results.pt", "-o", tmp_path / "v.html"], capsys
    )
    assert rc == 0, se
    rc, _, se, _ = run(["export", tmp_path / "o.npz", "--to", "gvhmr", "--template", REAL / "hmr4d_results.pt",
                        "-o", tmp_path / "refined" / "hmr4d_results.pt"], capsys)
    assert rc == 0, se


# -- round 6: what --stream honours (the refusals of what it would ignore: tests/test_cli_paths_modes.py) ----------
STREAM_HONOURS = [["--contact-energy", "on"], ["--ground", "y=0"], ["--wo-vel-acc"], ["--camera-smoothing", "2"],
                  ["--no-postproc"], ["--cue-gate", "off"]]


def test_stream_honours_each_refine_flag(demo, tmp_path, capsys):
    """Each refine flag that --stream takes changes the streamed output (it reaches every window's solve), and the
    report's config says so; --no-scale-calibration reaches the config (the demo's scale is 1 either way)."""
    base = ["--stream", "--latency", "0.5", "--report", tmp_path / "r.json"]
    _, _, _, z0 = _refined(capsys, demo / "init.npz", tmp_path / "o.npz", *base)
    for extra in STREAM_HONOURS:
        _, _, _, z = _refined(capsys, demo / "init.npz", tmp_path / "o.npz", *base, *extra)
        assert np.abs(z["joints_world"] - z0["joints_world"]).max() > 1e-5, extra
    cfg = json.loads((tmp_path / "r.json").read_text())["config"]
    assert cfg["solver"] == "lm" and cfg["stream"]["latency_s"] == 0.5
    _refined(capsys, demo / "init.npz", tmp_path / "o.npz", *base, "--no-scale-calibration", "--wo-vel")
    cfg = json.loads((tmp_path / "r.json").read_text())["config"]
    assert cfg["scale_calibration"] is False and cfg["use_vel"] is False and cfg["use_acc"] is True


@pytest.mark.parametrize("where", ["before the input", "after the input", "at the end", "with on", "batch"])
def test_a_bare_contact_energy_takes_no_word_from_the_command_line(demo, tmp_path, capsys, where):
    """``--contact-energy`` with no value is ``on`` wherever it stands: argparse would give an optional value the
    next word, so ``refine --contact-energy INPUT -o OUT`` read the input path as the flag's value (exit 2,
    "invalid choice") in round 8. The report's config holds the term's weights only when it is on."""
    src, rep = demo / "init.npz", tmp_path / "r.json"
    out = tmp_path / ("out" if where == "batch" else "o.npz")
    argv = {"before the input": ["refine", "--contact-energy", src, "-o", out],
            "after the input": ["refine", src, "--contact-energy", "-o", out],
            "at the end": ["refine", src, "-o", out, "--contact-energy"],
            "with on": ["refine", "--contact-energy", "on", src, "-o", out],
            "batch": ["batch", "--contact-energy", src, "-o", out]}[where]
    extra = [] if where == "batch" else ["--report", rep]
    rc, _, se, _ = run([*argv, "--quiet", *extra], capsys)
    assert rc == 0, se
    if where == "batch":
        assert finite_npz(out / "init.npz")["joints_world"].shape[0] == 60
        return
    finite_npz(out)
    assert json.loads(rep.read_text())["config"]["contact_energy"]["weight"] > 0


def test_bare_on_off_flags_rewrites_only_a_bare_flag():
    from htd_refine.cli import bare_on_off_flags

    assert bare_on_off_flags(["refine", "--contact-energy", "a.npz"]) == ["refine", "--contact-energy=on", "a.npz"]
    assert bare_on_off_flags(["refine", "a.npz", "--contact-energy"]) == ["refine", "a.npz", "--contact-energy=on"]
    for v in ("on", "off", "OFF", "velocity"):
        assert bare_on_off_flags(["refine", "--contact-energy", v, "a"]) == ["refine", "--contact-energy", v, "a"]
    assert bare_on_off_flags(["refine", "--", "--contact-energy"]) == ["refine", "--", "--contact-energy"]
