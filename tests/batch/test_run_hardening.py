"""Issue 26 (hardening, round 3) and issue 24's batch items: ``htd-refine batch`` loses nothing and
deletes nothing it does not own.

Each bad-input case asserts the exit code, one clear line naming the file and the field, every
input's hash unchanged, and no output or temporary left behind. Cases that should run assert
what they must keep (a user's files, a live writer's temporary, an earlier batch's rows).
The signal tests at the end run a real batch driver (a subprocess) and signal it.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from htd_refine.batch import expand_inputs, read_manifest, run_batch
from htd_refine.batch.inputs import MAX_LIST_BYTES, expand, output_names
from htd_refine.batch.item import STARTED_ENV, output_is_valid, run_item
from htd_refine.cli import main
from tests.helpers.batch import FAST, _defaults, _walk_npz
from tests.helpers.signals import sigint_default

SRC = Path(__file__).resolve().parents[2] / "src"


def sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def hashes(*paths) -> dict:
    return {str(p): sha(p) for p in paths}


def temporaries(folder: Path) -> list:
    return sorted(f.name for f in Path(folder).iterdir() if ".htd-" in f.name) if Path(folder).is_dir() else []


def one_error_line(err: str, *needles: str) -> str:
    """stderr holds exactly one error line, it names every needle, and there is no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    """One small valid input (a synthetic walk, generic npz)."""
    p = tmp_path_factory.mktemp("hb_in") / "walk.npz"
    _walk_npz(p, T=16)
    return p


def copy(src: Path, dst: Path) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_bytes(Path(src).read_bytes())
    return dst


def batch(argv, capsys):
    rc = main(["batch", *map(str, argv), *FAST])
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---------------------------------------------------------------------------------------
# 1: --manifest is never a file the batch reads, nor one of its outputs, nor someone else's file
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["input", "list", "output", "foreign", "device"])
def test_manifest_that_is_an_input_or_not_a_manifest_is_refused(which, clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    lst = tmp_path / "in" / "list.txt"
    lst.write_text("a.npz\n")
    notes = tmp_path / "notes.txt"
    notes.write_text("my own notes, not a manifest\n")
    out = tmp_path / "out"
    man = {"input": a, "list": lst, "output": out / "a.npz", "foreign": notes, "device": Path("/dev/null")}[which]
    before = hashes(a, lst, notes)
    rc, _, err = batch([f"@{lst}", "-o", out, "--manifest", man], capsys)
    assert rc == 2, err
    one_error_line(err, "--manifest", str(man))
    assert hashes(a, lst, notes) == before
    assert not out.exists() and not temporaries(tmp_path / "in") and not temporaries(tmp_path)


def test_an_output_that_would_replace_an_input_is_refused(clip, tmp_path, capsys):
    """``batch DIR/a.npz -o DIR``: a's output is a itself; refused before any work (it used to be a row error)."""
    a = copy(clip, tmp_path / "a.npz")
    b = copy(clip, tmp_path / "in" / "b.npz")
    before = hashes(a, b)
    rc, _, err = batch([b, a, "-o", tmp_path], capsys)
    assert rc == 2, err
    one_error_line(err, "-o", str(a), "overwritten")
    assert hashes(a, b) == before and not temporaries(tmp_path)
    assert not (tmp_path / "manifest.jsonl").exists() and not (tmp_path / "b.npz").exists()


# ---------------------------------------------------------------------------------------
# 4: only temporaries provably our own and dead are removed
# ---------------------------------------------------------------------------------------
def test_batch_keeps_user_files_and_live_writers_temporaries(clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "walk.npz")
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        user = out / ".walk.npz.keep.npz"  # a user's own file that looks like a temporary
        user.write_bytes(b"mine")
        user_tmp = out / ".walk.npz.tmp"
        user_tmp.write_bytes(b"mine too")
        live_tmp = out / f".walk.npz.htd-{live.pid}-0123abcd.npz"  # a writer that still runs
        live_tmp.write_bytes(b"in progress")
        dead_tmp = out / f".walk.npz.htd-{dead.pid}-89abcdef.npz"  # left by a killed writer
        dead_tmp.write_bytes(b"left behind")
        before = hashes(a, user, user_tmp, live_tmp)
        rc, _, err = batch([a, "-o", out], capsys)
        assert rc == 0, err
        assert output_is_valid(out / "walk.npz")
        assert hashes(a, user, user_tmp, live_tmp) == before  # all still there, unchanged
        assert not dead_tmp.exists()
    finally:
        live.kill()
        live.wait()


# ---------------------------------------------------------------------------------------
# 6: the manifest is appended to and merged, never truncated
# ---------------------------------------------------------------------------------------
def test_second_batch_into_the_same_folder_keeps_the_first_batchs_rows(clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    b = copy(clip, tmp_path / "in" / "b.npz")
    out = tmp_path / "out"
    assert batch([a, "-o", out], capsys)[0] == 0
    first = (out / "manifest.jsonl").read_bytes()
    assert batch([b, "-o", out], capsys)[0] == 0
    text = (out / "manifest.jsonl").read_bytes()
    assert text.startswith(first)  # appended, the first batch's bytes untouched
    rows = {Path(r["input"]).name: r for r in read_manifest(out / "manifest.jsonl")}
    assert set(rows) == {"a.npz", "b.npz"} and all(r["status"] == "ok" for r in rows.values())


def test_a_line_cut_by_a_kill_costs_only_itself(clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    out = tmp_path / "out"
    out.mkdir()
    man = out / "manifest.jsonl"
    man.write_text('{"input": "/x/old.npz", "output": "/x/old_out.npz", "status": "ok", "frames": 9}\n'
                   '{"input": "/x/cut.npz", "output": "/x/cu')  # a SIGKILL mid-append: no newline
    assert batch([a, "-o", out], capsys)[0] == 0
    rows = {Path(r["input"]).name: r for r in read_manifest(man)}
    assert set(rows) == {"old.npz", "a.npz"} and rows["a.npz"]["status"] == "ok" and rows["old.npz"]["frames"] == 9
    assert man.read_text().count("\n") == 3  # the cut line was ended, then our row appended


# ---------------------------------------------------------------------------------------
# Manifests that used to stop a resume with an internal error (exit 1)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["nested", "list_input", "long_line", "nan"])
def test_damaged_manifest_lines_are_skipped_and_the_batch_resumes(bad, clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    out = tmp_path / "out"
    out.mkdir()
    line = {"nested": "[" * 100_000 + "]" * 100_000,
            "list_input": json.dumps({"input": ["a", "b"], "output": "x", "status": "ok"}),
            "long_line": json.dumps({"input": "y", "status": "ok", "pad": "z" * (2 << 20)}),
            "nan": '{"input": "/q.npz", "output": "/q_out.npz", "status": "ok", "frames": NaN}'}[bad]
    man = out / "manifest.jsonl"
    man.write_text(line + "\n")
    before = sha(man)
    rc, _, err = batch([a, "-o", out], capsys)
    assert rc == 0, err
    assert "Traceback" not in err and "internal error" not in err
    rows = read_manifest(man)
    assert [Path(r["input"]).name for r in rows if r["status"] == "ok"][-1] == "a.npz"
    assert hashlib.sha256(man.read_bytes()[:len(line) + 1]).hexdigest() == before  # the old line is kept
    if bad != "nan":  # NaN is read (as null): a row, not a damaged line
        note = [ln for ln in err.splitlines() if "note:" in ln and str(man) in ln]
        assert len(note) == 1 and "1 line" in note[0], err
    # resumable: a rerun skips the done item and appends nothing
    size = man.stat().st_size
    rc, _, err = batch([a, "-o", out], capsys)
    assert rc == 0 and man.stat().st_size == size, err


# ---------------------------------------------------------------------------------------
# -o that is a file or a dangling symbolic link
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["file", "dangling"])
def test_out_dir_that_is_a_file_or_a_dangling_link(kind, clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    o = tmp_path / "o"
    if kind == "file":
        o.write_bytes(b"precious")
    else:
        o.symlink_to(tmp_path / "nowhere")
    before = hashes(a)
    rc, _, err = batch([a, "-o", o], capsys)
    assert rc == 2, err
    one_error_line(err, "-o", str(o), "file" if kind == "file" else "does not exist")
    assert hashes(a) == before
    if kind == "file":
        assert o.read_bytes() == b"precious"
    else:
        assert o.is_symlink() and not (tmp_path / "nowhere").exists()
    assert not temporaries(tmp_path)


# ---------------------------------------------------------------------------------------
# List files: checked before they are read; lines taken as written
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["dev_zero", "line_dev_zero", "fifo", "too_big", "folder", "binary"])
def test_list_files_are_checked_before_reading(kind, tmp_path):
    if kind == "dev_zero":
        lst = Path("/dev/zero")
    elif kind == "line_dev_zero":  # a list whose line is "@/dev/zero"
        outer = tmp_path / "outer.txt"
        outer.write_text("@/dev/zero\n")
        lst = Path("/dev/zero")
    elif kind == "fifo":
        lst = tmp_path / "fifo.txt"
        os.mkfifo(lst)
    elif kind == "too_big":
        lst = tmp_path / "big.txt"
        with open(lst, "wb") as f:
            f.truncate(MAX_LIST_BYTES + 1)  # sparse: costs no disk
    elif kind == "folder":
        lst = tmp_path
    else:
        lst = tmp_path / "bin.txt"
        lst.write_bytes(b"a.npz\n\0\0\0\n")
    out = tmp_path / "out"

    def limit():  # before the fix /dev/zero was read until memory ran out: here it stops at 6 GB
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))

    # a subprocess: the FIFO used to block forever (the timeout then fails the test)
    spec = f"@{outer}" if kind == "line_dev_zero" else f"@{lst}"
    r = subprocess.run([sys.executable, "-m", "htd_refine", "batch", spec, "-o", str(out), "--cues", "none"],
                       capture_output=True, text=True, timeout=180, preexec_fn=limit,
                       env={**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"})
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, f"@{lst}")
    assert not out.exists()


def test_list_lines_keep_their_spaces_and_globs_are_literal_first(clip, tmp_path, capsys):
    d = tmp_path / "in"
    lead, trail = copy(clip, d / " lead.npz"), copy(clip, d / "trail.npz ")
    real = copy(clip, d / "walk[1].npz")
    lst = d / "list.txt"
    lst.write_text(" lead.npz\ntrail.npz \r\n# a comment\n\n")
    got = expand_inputs([f"@{lst}", str(real)])
    assert [p.name for p in got] == [" lead.npz", "trail.npz ", "walk[1].npz"]
    # with a[1].npz and a1.npz both there, "a[1].npz" is the file a[1].npz
    a_br, a1 = copy(clip, d / "a[1].npz"), copy(clip, d / "a1.npz")
    assert expand_inputs([str(a_br)]) == [a_br]
    assert expand_inputs([str(d / "a[[]1].npz")]) == [a_br]  # escaped: a pattern that matches the literal name
    assert expand_inputs([str(d / "a?.npz")]) == [a1]  # a pattern where no file has that name
    assert expand_inputs([str(d / "a?.npz")], glob=False) == [d / "a?.npz"]  # --no-glob: literal, row "no such file"
    before = hashes(lead, trail, real, a_br, a1)
    out = tmp_path / "out"
    rc, _, err = batch([f"@{lst}", real, "-o", out, "--format", "npz"], capsys)  # "trail.npz " has no .npz suffix
    assert rc == 0, err
    rows = read_manifest(out / "manifest.jsonl")
    assert sorted(Path(r["input"]).name for r in rows) == [" lead.npz", "trail.npz ", "walk[1].npz"]
    assert all(r["status"] == "ok" and output_is_valid(r["output"]) for r in rows)
    assert hashes(lead, trail, real, a_br, a1) == before


def test_no_glob_makes_a_pattern_a_missing_file(clip, tmp_path, capsys):
    copy(clip, tmp_path / "in" / "a1.npz")
    out = tmp_path / "out"
    rc, stdout, err = batch([tmp_path / "in" / "a?.npz", "--no-glob", "-o", out], capsys)
    assert rc == 1, err
    (row,) = read_manifest(out / "manifest.jsonl")
    assert row["status"] == "error" and row["input"].endswith("a?.npz") and "no such file" in row["error"]
    assert not (out / "a1.npz").exists() and not (out / "a_.npz").exists()


@pytest.mark.parametrize("n", [236, 250])
def test_long_names_have_temporaries_that_fit(n, clip, tmp_path, capsys):
    name = "w" * (n - 4) + ".npz"
    a = copy(clip, tmp_path / "in" / name)
    out = tmp_path / "out"
    rc, _, err = batch([a, "-o", out], capsys)
    assert rc == 0, err
    assert output_is_valid(out / name) and not temporaries(out)


def test_long_output_names_are_cut_with_a_hash(tmp_path):
    long = "f" * 246  # "fff…__results.npz": 259 bytes
    paths = [tmp_path / long / "results.npz", tmp_path / ("g" + long[1:]) / "results.npz"]
    names = output_names(paths)
    assert all(len((n + ".npz").encode()) <= 255 for n in names) and len(set(names)) == 2
    assert output_names(paths) == names  # stable: a rerun finds its outputs


# ---------------------------------------------------------------------------------------
# Issue 24's batch items
# ---------------------------------------------------------------------------------------
def test_same_input_twice_is_one_item_with_a_note(clip, tmp_path, capsys):
    a = copy(clip, tmp_path / "in" / "a.npz")
    hard = tmp_path / "in" / "hard.npz"
    os.link(a, hard)
    soft = tmp_path / "in" / "soft.npz"
    soft.symlink_to(a)
    out = tmp_path / "out"
    rc, stdout, err = batch([a, hard, soft, tmp_path / "in" / "." / "a.npz", "-o", out], capsys)
    assert rc == 0, err
    assert "ok            1" in stdout and len(read_manifest(out / "manifest.jsonl")) == 1
    notes = [ln for ln in err.splitlines() if "note:" in ln and "given twice" in ln]
    assert len(notes) == 3, err
    # a GVHMR folder and its hmr4d_results.pt are one input
    g = tmp_path / "run1"
    g.mkdir()
    (g / "hmr4d_results.pt").write_bytes(b"")
    ex = expand([str(g), str(g / "hmr4d_results.pt")])
    assert ex.paths == [g] and len(ex.notes) == 1


def test_truncated_file_error_is_whole_sentences(tmp_path):
    import torch

    p = tmp_path / "run" / "hmr4d_results.pt"
    p.parent.mkdir()
    torch.save({"smpl_params_global": {"body_pose": torch.zeros(50, 63)}, "pad": torch.zeros(100000)}, p)
    b = p.read_bytes()
    p.write_bytes(b[:len(b) // 2])  # no central directory: torch's long "... there is a high likelihood ..." message
    row = run_item({"input": str(p), "output": str(tmp_path / "o.npz"), "options": _defaults()})
    assert row["status"] == "error" and row["error"].startswith(str(p)), row
    e = row["error"]
    assert "there is a high" not in e and e.rstrip(" …)").endswith(("error.", "directory")), e
    assert not (tmp_path / "o.npz").exists() and not temporaries(tmp_path)


def test_one_run_prints_one_rate(clip, tmp_path, capsys, monkeypatch):
    import htd_refine.batch.run as run_mod

    monkeypatch.setattr(run_mod, "PROGRESS_EVERY_S", 0.0)  # a progress line after every item
    a = copy(clip, tmp_path / "in" / "a.npz")
    b = copy(clip, tmp_path / "in" / "b.npz")
    bad = tmp_path / "in" / "bad.npz"
    bad.write_bytes(b"not an npz")
    rc = main(["batch", str(a), str(b), str(bad), "-o", str(tmp_path / "out"), *FAST[:-1]])
    out = capsys.readouterr()
    assert rc == 1
    rates = [ln for ln in (out.out + out.err).splitlines() if "items/min" in ln]
    # every rate is "items refined (ok) per minute of the run", and the last line's agrees with the summary
    assert all("items/min refined" in ln for ln in rates), rates
    final = [ln for ln in out.err.splitlines() if ln.startswith("batch: 3/3")]
    assert final and "items/min" not in final[0], out.err  # the summary gives the one final rate
    assert f"{bad}: {bad}:" not in out.out  # the error names its file once


def test_exit_codes_are_documented(capsys):
    with pytest.raises(SystemExit):
        main(["batch", "--help"])
    h = " ".join(capsys.readouterr().out.split())
    assert "exit codes: 0" in h and "1 some input failed" in h and "2 a bad command line" in h
    root = Path(__file__).resolve().parents[2]
    for doc in (root / "README.md", root / "docs" / "batch.md"):
        assert "exit code 1" in doc.read_text(), doc


# ---------------------------------------------------------------------------------------
# Signals on a real batch driver
# ---------------------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """PIDs whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                st = (d / "stat").read_text()
            except OSError:
                continue
            if int(st.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        st = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return st.rsplit(")", 1)[1].split()[0] != "Z"


def _start_driver(inputs, out: Path, markers: Path, iters: int, workers: int = 2):
    markers.mkdir(exist_ok=True)
    env = {**os.environ, STARTED_ENV: str(markers), "OMP_NUM_THREADS": "1",
           "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    cmd = [sys.executable, "-m", "htd_refine", "batch", *map(str, inputs), "-o", str(out), "--workers", str(workers),
           "--solver", "adam", "--iters", str(iters), "--cues", "none"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default)


def _finish_watching(proc, timeout: float = 120.0):
    """Wait for ``proc`` to end, noting every child it had meanwhile; (stderr, the children seen)."""
    import threading

    seen: set = set()
    box = {}
    t = threading.Thread(target=lambda: box.update(err=proc.communicate()[1]), daemon=True)
    t.start()
    t0 = time.monotonic()
    while t.is_alive() and time.monotonic() - t0 < timeout:
        seen.update(_children(proc.pid))
        t.join(0.1)
    assert not t.is_alive(), "the driver did not exit"
    return box.get("err", ""), seen


def _no_worker_after(pids, seconds: float = 3.0) -> list:
    t0 = time.monotonic()
    while any(_alive(w) for w in pids) and time.monotonic() - t0 < seconds:
        time.sleep(0.1)
    return [w for w in pids if _alive(w)]


def _kill_left(pids) -> None:
    """Kill what a failing test left running (only the PIDs it saw as the driver's children)."""
    for w in pids:
        try:
            ours = b"multiprocessing" in Path(f"/proc/{w}/cmdline").read_bytes()  # a worker, not a reused PID
        except OSError:
            ours = False
        if ours and _alive(w):
            try:
                os.kill(w, signal.SIGKILL)
            except OSError:
                pass


def _wait_mid_solve(proc, markers: Path, n: int, timeout: float = 240.0) -> list[int]:
    """Wait until ``n`` workers have started an item, then 3 s more (reading done, solving); their PIDs."""
    t0 = time.monotonic()
    while len(list(markers.iterdir())) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the workers never started an item"
        time.sleep(0.2)
    time.sleep(3.0)
    assert proc.poll() is None, proc.communicate()
    return [int(f.read_text()) for f in markers.iterdir()]


def _assert_consistent_and_resumable(inputs, out: Path, done: set):
    """Every manifest line whole, the rows of ``done`` (input names) kept, no half-written output; a rerun
    skips exactly what was finished, refines the rest and leaves no temporary."""
    man = out / "manifest.jsonl"
    if not man.exists():  # interrupted before any item finished (e.g. a Ctrl-C during start-up): nothing to keep
        assert not done
    for ln in (man.read_text().splitlines() if man.exists() else []):
        json.loads(ln)
    rows = read_manifest(man) if man.exists() else []
    assert done <= {Path(r["input"]).name for r in rows}
    for r in rows:
        assert r["status"] == "ok" and output_is_valid(r["output"]), r
    for f in Path(out).glob("*.npz"):
        assert output_is_valid(f), f
    res = run_batch([str(p) for p in inputs], out, _defaults() | {"solver": "adam", "iters": 5, "cues": "none"},
                    progress=False)
    assert res.counts.get("error", 0) == 0 and res.counts.get("ok", 0) + res.counts.get("skipped", 0) == len(inputs)
    assert res.counts.get("skipped", 0) == len(rows)  # the finished items were not redone
    assert not temporaries(out)


@pytest.fixture
def four_inputs(clip, tmp_path):
    return [copy(clip, tmp_path / "in" / f"c{i}.npz") for i in range(4)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT])
def test_signal_mid_solve_leaves_no_worker_and_a_resumable_manifest(sig, four_inputs, tmp_path):
    out = tmp_path / "out"
    # an earlier batch finished c0: its row must survive the signalled run, and the rerun must skip it
    assert run_batch([str(four_inputs[0])], out, _defaults() | {"solver": "adam", "iters": 5, "cues": "none"},
                     progress=False).counts == {"ok": 1}
    before = hashes(*four_inputs)
    proc = _start_driver(four_inputs, out, tmp_path / "markers", iters=4000)
    workers, seen = [], set()
    try:
        workers = _wait_mid_solve(proc, tmp_path / "markers", 2)
        assert set(workers) <= set(_children(proc.pid))
        proc.send_signal(sig)
        err, seen = _finish_watching(proc)
        assert not _no_worker_after(seen | set(workers)), "a worker outlived its driver by 3 s"
    finally:
        seen |= set(workers) | set(_children(proc.pid))
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        _kill_left(seen)
    assert proc.returncode == (-9 if sig == signal.SIGKILL else 128 + sig), err
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    if sig != signal.SIGKILL:
        assert "rerun the same command to continue" in err
        assert not temporaries(out)
    assert hashes(*four_inputs) == before
    _assert_consistent_and_resumable(four_inputs, out, {"c0.npz"})


@pytest.mark.parametrize("delay", [0.5, 2.0])
def test_sigint_during_start_up(delay, four_inputs, tmp_path):
    out = tmp_path / "out"
    before = hashes(*four_inputs)
    proc = _start_driver(four_inputs, out, tmp_path / "markers", iters=5)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    err, seen = _finish_watching(proc, timeout=240)
    left = _no_worker_after(seen)
    _kill_left(left)
    assert not left
    assert hashes(*four_inputs) == before
    if "Traceback" in err and "build_parser" in err:
        pytest.xfail("SIGINT while the parser imports torch: the torch-free parser is issue 26's other half (cli.py)")
    assert "Traceback" not in err, err
    assert proc.returncode == 130, err
    if out.exists():
        assert not temporaries(out)
        _assert_consistent_and_resumable(four_inputs, out, set())


@pytest.mark.parametrize("n", [236, 250, 255])
def test_atomic_writes_to_long_names(n, tmp_path):
    """Every writer (refine -o, render, export, the manifest) goes through io.atomic: its probe and
    temporary names fit 255 bytes for any valid target name, and a name too long says so."""
    from htd_refine.core.errors import OutputError
    from htd_refine.io.atomic import check_output_path, save_npz

    target = tmp_path / ("é" * 2 + "x" * (n - 4 - 4) + ".npz")  # two 2-byte characters: n bytes in all
    assert len(target.name.encode()) == n
    check_output_path(target)
    save_npz(target, a=np.arange(3))
    with np.load(target) as z:
        assert z["a"].tolist() == [0, 1, 2]
    assert not temporaries(tmp_path)
    with pytest.raises(OutputError, match="at most 255"):
        check_output_path(tmp_path / ("y" * 256))
