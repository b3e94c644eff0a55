"""WHAM/joblib files are read by htd-refine's own parser: with joblib absent, and with the oldest and
newest joblib versions the project allows writing the files, nothing in them is ever executed.

Other joblib versions are found in target folders (``pip install --target DIR joblib==X``) listed in
``HTD_TEST_JOBLIB_DIRS`` (``os.pathsep``-separated); tests for a version that is not there skip. No
network at test time.
"""
from __future__ import annotations

import glob
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

HIDE_JOBLIB = textwrap.dedent("""
    import sys
    class _Block:
        def find_spec(self, name, path=None, target=None):
            if name == "joblib" or name.startswith("joblib."):
                raise ImportError("joblib is hidden in this test")
    sys.meta_path.insert(0, _Block())
""")

WRITE = textwrap.dedent("""
    import os, sys
    import numpy as np, joblib
    out, marker = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(0)
    T = 12
    t = np.arange(T) / 30.0
    go = np.stack([0.1 * np.sin(t), 0.5 + 0.3 * t, 0.05 * np.cos(2 * t)], -1)
    bp = 0.2 * rng.standard_normal((T, 69))
    tr = np.stack([0.8 * t, 1.2 + 0.0 * t, 3.0 + 0.3 * t], -1)
    track = {"pose": np.concatenate([go, bp], 1).astype(np.float32), "trans": tr.astype(np.float32),
             "pose_world": np.concatenate([go, bp], 1).astype(np.float32), "trans_world": tr.astype(np.float32),
             "betas": np.zeros((T, 10), np.float32), "verts": np.zeros((T, 5, 3), np.float32),
             "frame_ids": np.arange(T)}
    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + marker,))
    joblib.dump({0: track}, os.path.join(out, "good.pkl"))
    joblib.dump({0: track}, os.path.join(out, "good_z.pkl"), compress=3)
    evil = dict(track, verts=np.array([Evil(), 1], dtype=object))
    joblib.dump({0: evil}, os.path.join(out, "evil.pkl"))
    joblib.dump({0: evil}, os.path.join(out, "evil_z.pkl"), compress=("gzip", 3))
    print(joblib.__version__)
""")

READ = textwrap.dedent("""
    import sys
    from htd_refine.cli import main
    codes = [main(["inspect", p]) for p in sys.argv[1:]]
    print("CODES", codes, "joblib imported:", "joblib" in sys.modules)
""")


def _joblib_dirs() -> dict:
    spec = os.environ.get("HTD_TEST_JOBLIB_DIRS")
    dirs = spec.split(os.pathsep) if spec else sorted(glob.glob("/tmp/h1/joblib*"))
    out = {}
    for d in dirs:
        init = Path(d) / "joblib" / "__init__.py"
        if init.exists():
            ver = next((ln.split("=")[1].strip().strip("\"'") for ln in init.read_text().splitlines()
                        if ln.startswith("__version__")), "?")
            out[ver] = d
    return out


def _run(code: str, *args, pythonpath=None, timeout=180):
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _check_reads(tmp_path, marker, hide=False, pythonpath=None):
    files = [tmp_path / n for n in ("good.pkl", "good_z.pkl", "evil.pkl", "evil_z.pkl")]
    r = _run((HIDE_JOBLIB if hide else "") + READ, *files, pythonpath=pythonpath)
    assert "CODES [0, 0, 2, 2]" in r.stdout, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert "object array" in r.stderr and "evil.pkl" in r.stderr
    assert not marker.exists()
    return r


def test_installed_joblib_files_read_with_joblib_hidden(tmp_path):
    pytest.importorskip("joblib")
    marker = tmp_path / "pwned"
    w = _run(WRITE, tmp_path, marker)
    assert w.returncode == 0, w.stderr
    r = _check_reads(tmp_path, marker, hide=True)
    assert "joblib imported: False" in r.stdout


VERSIONS = _joblib_dirs()


@pytest.mark.parametrize("version", sorted(VERSIONS) or ["none"])
def test_files_written_by_other_joblib_versions(tmp_path, version):
    if version == "none":
        pytest.skip("no joblib target folders (pip install --target DIR joblib==1.2.0; set HTD_TEST_JOBLIB_DIRS)")
    d = VERSIONS[version]
    marker = tmp_path / "pwned"
    w = _run(WRITE, tmp_path, marker, pythonpath=d)
    if w.returncode != 0:
        pytest.skip(f"joblib {version} cannot write with this NumPy/Python: {w.stderr.strip().splitlines()[-1]}")
    assert w.stdout.strip() == version
    # our reader, with that joblib importable (it must not be used)
    _check_reads(tmp_path, marker, pythonpath=d)
    # the payload is live: joblib < 1.6 itself runs it (this is what the parser protects against)
    if tuple(int(x) for x in version.split(".")[:2]) < (1, 6):
        _run("import sys, joblib; joblib.load(sys.argv[1])", tmp_path / "evil.pkl", pythonpath=d)
        assert marker.exists(), "the malicious test file did not carry a live payload"
