"""Hardening, round 3 (issue 26): the newer surfaces (outputs, cache, checkpoints, camera files, viewer, render).

Refused cases assert, as the bad-input tables do (tests/helpers/bad_inputs.py): exit code 2, no traceback, one
line naming the file (or option) and the field, inputs unchanged, no output or temporary left. Cases where the
right answer is to go on (a damaged cache entry is recomputed) assert the output is sound and the damage is named.
The batch driver's cases are in tests/commands/test_batch.py and tests/batch/test_run_hardening.py.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import htd_refine
from htd_refine.cues.predict import shipped_model_path
from tests.helpers.bad_inputs import (
    FAST,
    T,
    check_refused,
    npz_fields,
    run_main,
    snapshot,
    write_eval,
    write_gvhmr,
    write_keypoints,
    write_npz,
    write_tram,
)
from tests.helpers.hazards import HAZARDS, _page, plain_pages
from tests.helpers.mp4 import _box, _tkhd, sparse_mp4

SRC = Path(htd_refine.__file__).resolve().parents[1]  # subprocesses run the package under test
TRAIN_CKPT = Path(__file__).resolve().parents[1] / "checkpoints" / "pva_keypoint.ckpt.pt"


def refused(argv, capsys, tmp_path, names, out=None):
    """check_refused, and the message is exactly one line."""
    err = check_refused(argv, capsys, tmp_path, names, out=out)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("htd-refine "), err
    return lines[0]


# ---------------------------------------------------------------------------------------
# One rule for every output: never an input of the same command
# ---------------------------------------------------------------------------------------
def _model(tmp):
    m = tmp / "model.pt"
    shutil.copy(shipped_model_path(), m)
    return m


OUTPUT_IS_INPUT = {
    # item 2: eval-pva --json onto the --model file (used to be overwritten, exit 0)
    "eval-pva-json-is-model": lambda tmp: (lambda m: (["eval-pva", "--mocap", tmp, "--model", m, "--json", m], m))(
        _model(tmp)
    ),
    "predict-pva-out-is-model": lambda tmp: (lambda k, m: (["predict-pva", k, "--model", m, "-o", m], m))(
        write_keypoints(tmp), _model(tmp)
    ),
    "refine-out-is-camera": lambda tmp: (lambda p, c: (["refine", p, "--camera", c, "-o", c, *FAST], c))(
        write_npz(tmp), write_npz(tmp, name="cam.npz")
    ),
    "refine-report-is-pva-model": lambda tmp: (
        lambda p, m: (["refine", p, "--pva-model", m, "--report", m, "-o", tmp / "o.npz", *FAST], m)
    )(write_npz(tmp), _model(tmp)),
    "refine-out-is-body-model": lambda tmp: (lambda p, b: (["refine", p, "--body-model", b, "-o", b, *FAST], b))(
        write_npz(tmp), write_npz(tmp, name="SMPL_NEUTRAL.npz")
    ),
    "refine-out-is-gvhmr-video": lambda tmp: (
        lambda g: (
            ["refine", g, "--video", "auto", "-o", g.parent / "0_input_video.mp4", *FAST],
            g.parent / "0_input_video.mp4",
        )
    )(_gvhmr_with_video(tmp)),
    "view-out-is-gt": lambda tmp: (lambda p, g: (["view", p, "--gt", g, "-o", g], g))(
        write_npz(tmp), write_npz(tmp, name="gt.npz")
    ),
    "render-out-is-video": lambda tmp: (lambda p, v: (["render", p, "--video", v, "-o", v], v))(
        write_npz(tmp), _video(tmp)
    ),
    "keypoints-out-is-boxes-side-file": lambda tmp: (
        lambda v, g: (["keypoints", v, "--boxes", g, "-o", g / "side.npz"], g / "side.npz")
    )(_video(tmp), _gvhmr_with_side_npz(tmp)),
    "train-pva-out-is-resume": lambda tmp: (lambda c: (["train-pva", "--mocap", tmp, "--resume", c, "--out", c], c))(
        _train_ckpt(tmp)
    ),
    "eval-json-is-gt": lambda tmp: (lambda p, g: (["eval", "--pred", p, "--gt", g, "--json", g], g))(
        write_eval(tmp, "pred.npz"), write_eval(tmp, "gt.npz")
    ),
}


def _video(tmp, n=T):
    from tests.helpers.video import write_video

    return write_video(tmp / "v.mp4", n=n, size=(64, 48))


def _gvhmr_with_video(tmp):
    g = write_gvhmr(tmp / "g")
    from tests.helpers.video import write_video

    write_video(tmp / "g" / "0_input_video.mp4", n=T, size=(64, 48))
    return g


def _gvhmr_with_side_npz(tmp):
    write_gvhmr(tmp / "g")
    np.savez(tmp / "g" / "side.npz", x=np.zeros(3))
    return tmp / "g"


def _train_ckpt(tmp):
    if not TRAIN_CKPT.exists():
        pytest.skip(f"{TRAIN_CKPT} (the shipped model's training checkpoint) is not in this checkout")
    c = tmp / "run.ckpt.pt"
    shutil.copy(TRAIN_CKPT, c)
    return c


@pytest.mark.parametrize("name", sorted(OUTPUT_IS_INPUT))
def test_an_output_is_never_an_input_of_the_same_command(name, tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        argv, target = OUTPUT_IS_INPUT[name](tmp_path)
    line = refused(argv, capsys, tmp_path, [target])
    assert "input" in line, line


def test_check_outputs_refuses_two_outputs_on_one_file_even_with_force(tmp_path):
    import argparse

    from htd_refine.core.errors import OutputError
    from htd_refine.io.atomic import check_outputs

    p = write_npz(tmp_path)
    args = argparse.Namespace(input=str(p), cues="auto", video="auto", force=True)
    assert check_outputs(args, [("-o", tmp_path / "a.npz"), ("--report", None)]) == [tmp_path / "a.npz"]
    assert check_outputs(args, [("-o", p)])  # --force: an input may be replaced (read in full first)
    with pytest.raises(OutputError, match="--report .*also the -o output"):
        check_outputs(args, [("-o", tmp_path / "a.npz"), ("--report", tmp_path / "a.npz")])


# ---------------------------------------------------------------------------------------
# Item 3: a people file with duplicate person ids
# ---------------------------------------------------------------------------------------
def _people_file(tmp, ids=(0, 0)):
    from htd_refine.io.people import people_arrays
    from htd_refine.io.readers import read_input

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = read_input(write_npz(tmp, name="one.npz"))
    a = people_arrays([s, s], np.arange(T), s.R_w2c, s.t_w2c, s.K)
    a["person_ids"] = np.array(ids, np.int64)
    p = tmp / "people.npz"
    np.savez(p, **a)
    (tmp / "one.npz").unlink()
    return p


def test_export_of_people_with_duplicate_ids_is_refused(tmp_path, capsys):
    p = _people_file(tmp_path)
    refused(["export", p, "--to", "bvh", "-o", tmp_path / "o.bvh"], capsys, tmp_path, [p, "person_ids"])
    assert not list(tmp_path.glob("o_track*"))
    # distinct ids: one file each
    q = _people_file(tmp_path / "ok", ids=(3, 5)) if (tmp_path / "ok").mkdir() is None else None
    rc, err = run_main(["export", q, "--to", "bvh", "-o", tmp_path / "ok" / "o.bvh"], capsys)
    assert rc == 0, err
    assert sorted(f.name for f in (tmp_path / "ok").glob("o_track*")) == ["o_track3.bvh", "o_track5.bvh"]


# ---------------------------------------------------------------------------------------
# Item 5: export --to gvhmr --template keeps float precision, never an integer or bool dtype
# ---------------------------------------------------------------------------------------
def test_export_gvhmr_template_with_integer_and_bool_fields_writes_the_values(tmp_path, capsys):
    f = npz_fields(family="smplx")
    src = tmp_path / "in.npz"
    np.savez(src, **f)
    g = write_gvhmr(tmp_path / "g", **{"smpl_params_global.body_pose": torch.zeros(T, 63, dtype=torch.int64),
                                        "smpl_params_global.global_orient": torch.zeros(T, 3, dtype=torch.bool),
                                        "smpl_params_global.transl": torch.zeros(T, 3, dtype=torch.float64)})
    out = tmp_path / "o.pt"
    rc, err = run_main(["export", src, "--to", "gvhmr", "--template", g, "-o", out], capsys)
    assert rc == 0, err
    d = torch.load(out, weights_only=True)["smpl_params_global"]
    assert d["body_pose"].is_floating_point() and d["global_orient"].is_floating_point()
    np.testing.assert_allclose(d["body_pose"].numpy(), f["body_pose"], atol=1e-6)
    assert np.abs(d["global_orient"].numpy()).max() > 1  # the values, not True
    assert d["transl"].dtype == torch.float64  # a float template keeps its precision


def test_export_template_with_a_wham_track_that_is_a_list(tmp_path, capsys):
    import pickle

    src = write_npz(tmp_path)
    w = tmp_path / "w" / "wham_output.pkl"
    w.parent.mkdir()
    w.write_bytes(pickle.dumps({0: [1, 2, 3]}, protocol=4))
    refused(
        ["export", src, "--to", "wham", "--template", w, "-o", tmp_path / "o.pkl"], capsys, tmp_path, [w, "track 0"]
    )


# ---------------------------------------------------------------------------------------
# --camera files (exit 1 before)
# ---------------------------------------------------------------------------------------
CAMERA_CASES = {
    "string-rotations": ({"world_cam_R": np.full((T, 3, 3), "a")}, "world_cam_R"),
    "text-focal": ({"img_focal": np.array("wide")}, "img_focal"),
    "one-value-centre": ({"img_center": np.array([640.0], np.float32)}, "img_center"),
    "world-cam-T-40x2": ({"world_cam_T": np.zeros((40, 2), np.float32)}, "world_cam_T"),
    "world-cam-T-1e300": ({"world_cam_T": np.full((T, 3), 1e300)}, "world_cam_T"),
}


@pytest.mark.parametrize("name", sorted(CAMERA_CASES))
def test_bad_tram_camera_file(name, tmp_path, capsys):
    changes, field = CAMERA_CASES[name]
    src = write_npz(tmp_path)
    cam = write_tram(tmp_path / "t", cam_changes=changes) / "camera.npy"
    refused(["refine", src, "--camera", cam, "-o", tmp_path / "o.npz", *FAST], capsys, tmp_path, [cam, field],
            out=tmp_path / "o.npz")


def test_camera_npz_t_w2c_1e300_names_the_camera_file_without_warnings(tmp_path):
    src = write_npz(tmp_path)
    cam = tmp_path / "cam.npz"
    np.savez(cam, R_w2c=np.tile(np.eye(3), (T, 1, 1)), t_w2c=np.full((T, 3), 1e300))
    before = snapshot(tmp_path)
    r = subprocess.run([sys.executable, "-W", "always", "-m", "htd_refine", "refine", str(src), "--camera", str(cam),
                        "-o", str(tmp_path / "o.npz"), *FAST], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1"))
    assert r.returncode == 2, r.stderr
    assert "RuntimeWarning" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert str(cam) in last and "t_w2c" in last and str(src) not in last, r.stderr
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------------------------
# Checkpoints: train-pva --resume and eval-pva --model as cleanly as predict-pva (exit 1 before)
# ---------------------------------------------------------------------------------------
def _bad_ckpt(tmp, kind):
    p = tmp / "bad.pt"
    if kind == "random-bytes":
        p.write_bytes(os.urandom(500))
    elif kind == "shipped-model-as-resume":
        shutil.copy(shipped_model_path(), p)
    elif kind == "training-ckpt-as-model":
        shutil.copy(_train_ckpt(tmp), p)
    else:
        ck = torch.load(_train_ckpt(tmp) if kind.startswith("resume") else shipped_model_path(), weights_only=True)
        if kind == "resume-wrong-weight-shape":
            k = next(iter(ck["model"]))
            ck["model"][k] = torch.zeros(3)
        elif kind == "resume-huge-config":
            ck["model_config"]["d_model"] = 10 ** 7
        elif kind == "resume-step-negative":
            ck["step"] = -5
        elif kind == "resume-no-optimizer":
            ck["optimizer"] = [1, 2]
        elif kind == "model-nan-weights":
            k = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
            ck["state_dict"][k] = torch.full_like(ck["state_dict"][k], float("nan"))
        elif kind == "model-no-ranges":
            ck["extra"].pop("vel_range")
        elif kind == "model-config-not-a-dict":
            ck["config"] = "x"
        torch.save(ck, p)
    return p


RESUME_CASES = {"random-bytes": "training checkpoint", "shipped-model-as-resume": "format",
                "resume-wrong-weight-shape": "weight", "resume-huge-config": "weight",
                "resume-step-negative": "'step'", "resume-no-optimizer": "'optimizer'"}
MODEL_CASES = {"random-bytes": "PVA-Net model", "training-ckpt-as-model": "format", "model-nan-weights": "NaN",
               "model-no-ranges": "vel_range", "model-config-not-a-dict": "'config'"}


@pytest.mark.parametrize("kind", sorted(RESUME_CASES))
def test_train_pva_resume_bad_checkpoint(kind, tmp_path, capsys):
    c = _bad_ckpt(tmp_path, kind)
    refused(["train-pva", "--mocap", tmp_path, "--resume", c, "--out", tmp_path / "m.pt"], capsys, tmp_path,
            [c, "--resume", RESUME_CASES[kind]], out=tmp_path / "m.pt")


@pytest.mark.parametrize("kind", sorted(MODEL_CASES))
def test_eval_pva_model_bad_checkpoint(kind, tmp_path, capsys):
    c = _bad_ckpt(tmp_path, kind)
    refused(["eval-pva", "--mocap", tmp_path, "--model", c, "--json", tmp_path / "m.json"], capsys, tmp_path,
            [c, "--model", MODEL_CASES[kind]], out=tmp_path / "m.json")


def test_the_shipped_model_and_its_checkpoint_pass_the_checks():
    from htd_refine.cues.pva.checkpoint import check_model_file
    from htd_refine.cues.train import check_training_checkpoint

    check_model_file(shipped_model_path(), need_ranges=True)
    if TRAIN_CKPT.exists():
        assert check_training_checkpoint(TRAIN_CKPT)["step"] > 0


# ---------------------------------------------------------------------------------------
# --stream --latency (exit 1 before)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("lat", ["0.05", "nan", "-1", "inf"])
def test_stream_latency(lat, tmp_path, capsys):
    p = write_npz(tmp_path, n=40)
    refused(["refine", p, "--stream", "--latency", lat, "-o", tmp_path / "o.npz", *FAST], capsys, tmp_path,
            ["--latency"], out=tmp_path / "o.npz")


# ---------------------------------------------------------------------------------------
# view: --title with a byte that is not UTF-8; hazards in titles, labels and file names
# ---------------------------------------------------------------------------------------
def test_view_title_with_an_invalid_byte(tmp_path):
    p = write_npz(tmp_path)
    before = snapshot(tmp_path)
    r = subprocess.run([sys.executable, "-m", "htd_refine", "view", os.fsencode(p), "--title", b"walk \xff",
                        "-o", os.fsencode(tmp_path / "v.html")], capture_output=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=str(SRC), OMP_NUM_THREADS="1", LC_ALL="C.UTF-8"))
    err = r.stderr.decode("utf-8", "replace")
    assert r.returncode == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "--title" in err and "UTF-8" in err, err
    assert snapshot(tmp_path) == before


def _script_elements(text: str) -> tuple[int, dict]:
    """(number of script elements an HTML parser sees, text of each one with an id)."""
    from html.parser import HTMLParser

    class Scripts(HTMLParser):
        def __init__(self):
            super().__init__()
            self.n, self.data, self._in = 0, {}, None

        def handle_starttag(self, tag, attrs):
            if tag == "script":
                self.n += 1
                self._in = dict(attrs).get("id")

        def handle_endtag(self, tag):
            if tag == "script":
                self._in = None

        def handle_data(self, data):
            if self._in:
                self.data[self._in] = self.data.get(self._in, "") + data

    s = Scripts()
    s.feed(text)
    return s.n, s.data


@pytest.mark.parametrize("i", range(len(HAZARDS)))
def test_viewer_embeds_every_hazard_as_data(tmp_path, i):
    hazard = HAZARDS[i]
    plain = [_script_elements(p.read_text(encoding="utf-8"))[0] for p in plain_pages(tmp_path)]
    for page, n_plain in zip(_page(tmp_path, hazard, i)[:2], plain):
        text = page.read_text(encoding="utf-8")
        n, blocks = _script_elements(text)
        assert n == n_plain, "a hazard opened or closed a script element"
        data = json.loads(blocks["htd-data"])
        labels = [m["label"] for m in data["motions"]] + [data["title"]]
        assert any(hazard in x for x in labels), labels  # the text itself comes back, unescaped, through JSON
        body = text.split('id="htd-data">', 1)[1].split("</script>", 1)[0]
        assert "<" not in body and ">" not in body and "&" not in body


# ---------------------------------------------------------------------------------------
# Size checks before allocation: view frames 1e8 apart, render image_size 40000x40000
# ---------------------------------------------------------------------------------------
def test_view_of_frames_far_apart_is_refused_before_allocating(tmp_path, capsys):
    fr = np.arange(T)
    fr[-1] = 10 ** 8
    p = write_npz(tmp_path, frames=fr)
    refused(["view", p, "-o", tmp_path / "v.html"], capsys, tmp_path, [p, "frames"], out=tmp_path / "v.html")


def test_render_of_a_huge_image_size_is_refused_before_allocating(tmp_path, capsys):
    p = write_npz(tmp_path, image_size=np.array([40000, 40000]))
    refused(["render", p, "-o", tmp_path / "r.mp4", "--quiet"], capsys, tmp_path, [p, "image_size", "--scale"],
            out=tmp_path / "r.mp4")


def _peak_bytes(fn, *a):
    """(result, peak bytes Python allocated while ``fn`` ran)."""
    import tracemalloc

    tracemalloc.start()
    try:
        out = fn(*a)
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_mp4_size_seeks_past_a_2gb_mdat(tmp_path):
    from htd_refine.io import probe

    p = sparse_mp4(tmp_path / "big.mp4")
    assert p.stat().st_size > 2 << 30
    size, peak = _peak_bytes(probe.mp4_size, p)
    assert size == (1280, 720)
    assert peak < 1 << 20, peak  # headers only, whatever the file's size (the whole file was read before)
    assert probe.mp4_size(sparse_mp4(tmp_path / "rot.mp4", gap=10, rot=True)) == (720, 1280)


def test_mp4_size_of_many_tkhd_boxes_is_bounded(tmp_path):
    from htd_refine.io import probe

    p = tmp_path / "many.mp4"
    p.write_bytes(_box(b"moov", b"".join(_box(b"trak", _tkhd(0, 0)) for _ in range(8_000))))  # ~1 MB, no size
    size, peak = _peak_bytes(probe.mp4_size, p)
    assert size is None
    assert peak < 256 << 10, peak  # the rest of the file was copied at every tkhd before (quadratic)


def test_mp4_size_of_a_fifo(tmp_path):
    from htd_refine.io import probe

    fifo = tmp_path / "pipe.mp4"
    os.mkfifo(fifo)
    assert probe.mp4_size(fifo) is None  # never opened: open() on a FIFO would block


def test_inspect_with_a_2gb_video_sidecar(tmp_path, capsys):
    """The GVHMR reader looks at the .mp4 beside its input for the image size (item 9)."""
    g = write_gvhmr(tmp_path / "g")
    sparse_mp4(tmp_path / "g" / "0_input_video.mp4")
    rc, err = run_main(["inspect", g], capsys)
    assert rc == 0, err


# ---------------------------------------------------------------------------------------
# Item 7: the keypoints cache is an input: damaged entries are recomputed; never block on a FIFO
# ---------------------------------------------------------------------------------------
@pytest.fixture
def cache_env(tmp_path, monkeypatch):
    monkeypatch.setenv("HTD_REFINE_CACHE", str(tmp_path / "usercache"))
    return tmp_path


def _damage(entry: Path, kind: str):
    with np.load(entry) as z:
        d = {k: z[k] for k in z.files}
    L = d["landmarks"]
    if kind == "nan":
        L[:] = np.nan
        d["detected"][:] = True
    elif kind == "1e30":
        L[..., :2] = 1e30
        d["detected"][:] = True
    elif kind == "landmark-count":
        d["landmarks"] = np.ones(L.shape[:2] + (20, 4), np.float32)
    elif kind == "frames":
        d["frames"] = d["frames"] + 3
    entry.unlink()
    if kind == "fifo":
        os.mkfifo(entry)
    elif kind == "huge":
        with open(entry, "wb") as f:
            f.seek(200 << 20)
            f.write(b"x")
    else:
        np.savez(entry, **d)


@pytest.mark.parametrize("kind", ["nan", "1e30", "landmark-count", "frames", "fifo", "huge"])
def test_damaged_cache_entry_is_recomputed(kind, tmp_path, cache_env):
    from htd_refine.detect.extract import PersonBoxes, extract_landmarks
    from tests.helpers.video import FakeDetector, write_video

    v = write_video(tmp_path / "v.mp4", n=6)
    vh = hashlib.sha256(v.read_bytes()).hexdigest()
    boxes = np.tile([32.0, 24.0, 40.0], (6, 1))
    first = extract_landmarks(v, [PersonBoxes(0, boxes, "t")], progress=False, detector_factory=FakeDetector)
    (entry,) = (tmp_path / ".htd_refine_cache").glob("v.mp4.*.npz")
    _damage(entry, kind)
    logs, out = [], {}
    FakeDetector.calls = 0

    def go():
        out["res"] = extract_landmarks(v, [PersonBoxes(0, boxes, "t")], progress=False, detector_factory=FakeDetector,
                                       log=logs.append)
    th = threading.Thread(target=go, daemon=True)
    th.start()
    th.join(120)
    assert not th.is_alive(), "blocked on the cache entry"
    res = out["res"]
    assert not res.cached and FakeDetector.calls == 6
    np.testing.assert_array_equal(res.landmarks, first.landmarks)
    assert any(str(entry) in s and "recomputing" in s for s in logs), logs
    assert entry.is_file() and hashlib.sha256(v.read_bytes()).hexdigest() == vh
    again = extract_landmarks(v, [PersonBoxes(0, boxes, "t")], progress=False, detector_factory=FakeDetector)
    assert again.cached  # the damaged entry was replaced by a sound one


def test_cache_is_keyed_on_the_content(tmp_path, cache_env):
    from htd_refine.detect.extract import PersonBoxes, cache_key
    from tests.helpers.video import write_video

    v = write_video(tmp_path / "v.mp4", n=6)
    people = [PersonBoxes(0, np.tile([32.0, 24.0, 40.0], (6, 1)), "t")]
    k = cache_key(v, people, 0, 6)
    shutil.copy(v, tmp_path / "copy.mp4")
    assert cache_key(tmp_path / "copy.mp4", people, 0, 6) == k  # same content, same key
    st = v.stat()
    data = bytearray(v.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size and modification time, other content
    v.write_bytes(bytes(data))
    os.utime(v, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert cache_key(v, people, 0, 6) != k


def test_keypoints_command_with_a_nan_cache_entry(tmp_path, cache_env, capsys):
    pytest.importorskip("mediapipe", reason="the keypoints command runs BlazePose (pip install -e '.[keypoints]')")
    from htd_refine.cli import main
    from tests.helpers.video import write_video

    # a video with nobody in it: exit 2 (issue 24), but its (empty) detections are cached
    v = write_video(tmp_path / "empty.mp4", n=6, size=(96, 64))
    assert main(["keypoints", str(v), "-o", str(tmp_path / "kp.npz"), "--quiet"]) == 2
    (entry,) = (tmp_path / ".htd_refine_cache").glob("empty.mp4.*.npz")
    for kind in ("nan", "landmark-count"):
        _damage(entry, kind)  # "nan" marks every frame detected: trusted, it would come out as 6 NaN detections
        capsys.readouterr()
        out = tmp_path / f"kp_{kind}.npz"
        rc = main(["keypoints", str(v), "-o", str(out), "--quiet"])
        cap = capsys.readouterr()
        assert rc == 2 and "no person detected" in cap.err, cap.err  # recomputed: nobody, as the video shows
        assert not out.exists() and "cached" not in cap.out
        with np.load(entry) as z:  # the damaged entry was replaced by a sound one
            assert np.isfinite(z["landmarks"]).all() and not z["detected"].any()


def test_video_that_is_a_fifo_is_refused(tmp_path, capsys):
    fifo = tmp_path / "v.mp4"
    os.mkfifo(fifo)
    refused(["keypoints", fifo, "-o", tmp_path / "kp.npz"], capsys, tmp_path, [fifo, "regular file"],
            out=tmp_path / "kp.npz")


# ---------------------------------------------------------------------------------------
# Items 8 and render -o: a full disk (a small tmpfs; skipped where mounting is not allowed)
# ---------------------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode:
        pytest.skip(f"a full-disk test needs a small tmpfs (mount as root): {r.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(mnt: Path, leave: int):
    """Fill the tmpfs up to ``leave`` free bytes."""
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    with open(mnt / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


def test_report_on_a_full_disk_leaves_no_output(tmp_path, small_disk, capsys):
    src = write_npz(tmp_path, n=60)
    ok = tmp_path / "ok"
    rc, err = run_main(["refine", src, "-o", ok / "o.npz", "--report", ok / "r.json", *FAST], capsys)
    assert rc == 0, err
    o_size, r_size = (ok / "o.npz").stat().st_size, (ok / "r.json").stat().st_size
    page = 4096  # tmpfs counts whole pages
    assert r_size > page  # a report larger than the room left below
    _fill(small_disk, -(-o_size // page) * page + page)  # room for -o, not for the report
    before = snapshot(small_disk)
    rc, err = run_main(["refine", src, "-o", small_disk / "o.npz", "--report", small_disk / "r.json", *FAST], capsys)
    assert rc == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "r.json" in err and ".htd-" not in err, err
    assert not (small_disk / "o.npz").exists() and not (small_disk / "r.json").exists()
    assert snapshot(small_disk) == before, "a temporary or an output was left"


def test_render_on_a_full_disk_names_the_target(tmp_path, small_disk, capsys):
    from htd_refine.io.npz import save_sequence_npz
    from tests.helpers.scenes import _seq

    ref = tmp_path / "refined.npz"
    save_sequence_npz(ref, _seq(T=150, walk=1.0))
    _fill(small_disk, 4096)  # full while frames are muxed (exit 1, naming the temporary, before)
    out = small_disk / "r.mp4"
    before = snapshot(small_disk)
    rc, err = run_main(["render", ref, "-o", out, "--quiet"], capsys)
    assert rc == 2 and "Traceback" not in err, err
    assert str(out) in err and ".htd-" not in err and len(err.strip().splitlines()) == 1, err
    assert snapshot(small_disk) == before


def test_an_output_that_is_a_device_or_fifo_is_refused(tmp_path):
    """An atomic write renames over its target: as root, ``-o /dev/null`` would replace the device node."""
    from htd_refine.core.errors import OutputError
    from htd_refine.io.atomic import check_output_path
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for target in (Path("/dev/null"), fifo):
        with pytest.raises(OutputError, match="not a regular file"):
            check_output_path(target)
    assert Path("/dev/null").is_char_device() and fifo.is_fifo()
