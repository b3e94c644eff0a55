"""``htd-refine batch``: naming, lists and globs, a corrupt input among good ones, a worker killed
mid-item, resume, Ctrl-C, and a real local Ray instance giving the local pool's outputs exactly."""
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from htd_refine.batch import expand_inputs, plan_items, read_manifest, run_batch
from htd_refine.batch.inputs import output_names
from htd_refine.batch.item import CRASH_ENV, output_is_valid
from htd_refine.cli import main
from tests.helpers.batch import FAST, ITERS, _defaults, _walk_npz


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch_in")
    for i in range(3):  # three inputs that share the basename clip.npz
        _walk_npz(d / f"c{i}" / "clip.npz", seed=i)
    (d / "bad.npz").write_bytes(b"this is not an npz file")
    return d


@pytest.fixture(scope="module")
def local_run(inputs, tmp_path_factory):
    """The local pool (2 workers) on 3 good inputs + 1 corrupt one; c1's worker dies on its first attempt."""
    out = tmp_path_factory.mktemp("batch_out")
    mp = pytest.MonkeyPatch()
    mp.setenv(CRASH_ENV, "/c1/")
    try:
        rc = main(
            ["batch", str(inputs / "*" / "clip.npz"), str(inputs / "bad.npz"), "-o", str(out), "--workers", "2", *FAST]
        )
    finally:
        mp.undo()
    return rc, out


def test_output_names_unique_and_stable(tmp_path):
    paths = [Path("/d/a/run1/hmr4d_results.pt"), Path("/d/b/run1/hmr4d_results.pt"), Path("/d/x/clip.npz"),
             Path("/d/y/clip.npz"), Path("/d/z/walk.npz"), Path("/d/z/walk.pkl")]
    names = output_names(paths)
    assert len({n.lower() for n in names}) == len(names)
    assert names[0] == "a__run1__hmr4d_results" and names[1] == "b__run1__hmr4d_results"
    assert names[2] == "x__clip" and names[4:] == ["walk_npz", "walk_pkl"]
    assert output_names([paths[4]]) == ["walk"] and output_names([paths[0]]) == ["run1__hmr4d_results"]
    assert names == output_names(paths)


def test_expand_globs_lists_and_duplicates(inputs, tmp_path):
    lst = tmp_path / "list.txt"
    lst.write_text(f"# inputs\n{inputs / 'c0' / 'clip.npz'}\n\n{inputs / 'bad.npz'}\n")
    got = expand_inputs([str(inputs / "*" / "clip.npz"), f"@{lst}", str(inputs / "c0" / "clip.npz")])
    assert [p.parent.name for p in got] == ["c0", "c1", "c2", inputs.name]
    from htd_refine.core.errors import InputError

    with pytest.raises(InputError, match="matches no file"):
        expand_inputs([str(tmp_path / "nothing-*.npz")])
    items = plan_items([str(inputs / "*" / "clip.npz")], tmp_path / "o")
    assert [Path(i.output).name for i in items] == ["c0__clip.npz", "c1__clip.npz", "c2__clip.npz"]


def test_corrupt_input_is_recorded_and_killed_worker_is_retried(local_run, inputs):
    rc, out = local_run
    assert rc == 1  # one input failed
    rows = {Path(r["input"]).relative_to(inputs).as_posix(): r for r in read_manifest(out / "manifest.jsonl")}
    assert set(rows) == {"c0/clip.npz", "c1/clip.npz", "c2/clip.npz", "bad.npz"}
    bad = rows["bad.npz"]
    assert bad["status"] == "error" and "bad.npz" in bad["error"] and "npz" in bad["error"]
    assert not Path(bad["output"]).exists()
    for k in ("c0/clip.npz", "c1/clip.npz", "c2/clip.npz"):
        r = rows[k]
        assert r["status"] == "ok" and output_is_valid(r["output"]), r
        assert r["frames"] == 24 and r["iters"] == int(ITERS) and np.isfinite(r["energy_final"])
    assert rows["c1/clip.npz"]["attempts"] == 2 and rows["c0/clip.npz"]["attempts"] == 1
    assert (out / ".c1__clip.crashed").exists()  # the hook really killed the first attempt
    assert not [f for f in out.iterdir() if ".npz." in f.name]  # no temporary files left


def test_rerun_skips_everything_fast(local_run, inputs, monkeypatch):
    _, out = local_run
    import htd_refine.batch.local as local

    def boom(*a, **k):
        raise AssertionError("nothing should be refined again")

    monkeypatch.setattr(local, "run_local", boom)
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")}
    manifest_before = (out / "manifest.jsonl").read_bytes()
    t0 = time.perf_counter()
    res = run_batch([str(inputs / "*" / "clip.npz")], out, {}, progress=False)
    dt = time.perf_counter() - t0
    assert res.counts == {"skipped": 3}
    assert dt < 1.0  # the bound is 1 s per 100 items; 3 items on a loaded machine stay far below 1 s
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")} == before
    assert [r["status"] for r in res.rows] == ["skipped"] * 3 and all(r["frames"] == 24 for r in res.rows)
    # the manifest already said these are done: nothing appended; the first batch's rows (bad.npz too) all kept
    assert (out / "manifest.jsonl").read_bytes() == manifest_before
    rows = read_manifest(out / "manifest.jsonl")
    assert sorted(r["status"] for r in rows) == ["error", "ok", "ok", "ok"]


def test_ctrl_c_leaves_no_partial_output_and_a_consistent_manifest(inputs, tmp_path, monkeypatch):
    import htd_refine.batch.run as run_mod

    calls = []
    real = run_mod._Progress.update

    def interrupt_after_first(self, row):
        real(self, row)
        calls.append(row)
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod._Progress, "update", interrupt_after_first)
    with pytest.raises(KeyboardInterrupt) as e:
        run_batch([str(inputs / "*" / "clip.npz")], tmp_path, _defaults() | {"iters": 5, "cues": "none"},
                  workers=2, progress=False)
    rows = read_manifest(tmp_path / "manifest.jsonl")
    assert len(rows) == 1 and rows[0]["status"] == "ok" and e.value.result.interrupted
    assert not [f for f in tmp_path.iterdir() if ".npz." in f.name]
    outs = sorted(p.name for p in tmp_path.glob("*.npz"))
    assert all(output_is_valid(tmp_path / n) for n in outs) and len(outs) <= 2
    assert multiprocessing.active_children() == []


def test_ray_missing_says_how_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert main(["batch", str(tmp_path / "x.npz"), "-o", str(tmp_path / "o"), "--ray"]) == 2
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err


def test_ray_local_instance_matches_local_pool(local_run, inputs, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]'); the Ray backend is "
                                            "untested here")
    _, local_out = local_run
    monkeypatch.setenv(CRASH_ENV, "/c2/")  # set before ray.init: the local Ray workers inherit it
    ray.init(address="local", num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
             log_to_driver=False, configure_logging=False)
    try:
        opts = _defaults() | {"solver": "adam", "iters": int(ITERS), "cues": "none"}
        res = run_batch(
            [str(inputs / "*" / "clip.npz")], tmp_path, opts, ray_address="local", retries=2, progress=False
        )
    finally:
        ray.shutdown()
    assert res.counts == {"ok": 3}, res.rows
    assert (tmp_path / ".c2__clip.crashed").exists()  # a Ray worker died on c2 and the task was retried
    for name in ("c0__clip.npz", "c1__clip.npz", "c2__clip.npz"):
        with np.load(tmp_path / name) as a, np.load(local_out / name) as b:
            assert sorted(a.files) == sorted(b.files)
            for k in a.files:
                assert np.array_equal(a[k], b[k]), (name, k)
    assert json.loads((tmp_path / "manifest.jsonl").read_text().splitlines()[0])["status"] == "ok"
