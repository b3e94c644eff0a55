"""Start-up (issue 26): the parser builds without torch, and a Ctrl-C at any time meets main()'s handler.

The ``--help`` time itself is a benchmark figure (``python benchmarks/startup.py``), not a timed test.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.signals import sigint_default

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("torch", "roma", "scipy", "numpy", "cv2", "mediapipe")


def _env():
    return dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}", OMP_NUM_THREADS="1")


def test_build_parser_imports_no_heavy_module():
    code = ("import sys\nfrom htd_refine.cli import build_parser, COMMANDS\nparser, handlers = build_parser()\n"
            "assert len(handlers) == len(COMMANDS)\n"
            "bad = [type(h).__name__ for h in handlers.values() if not hasattr(h, '__file__')]\n"
            "print(' '.join(m for m in %r if m in sys.modules) or 'none', bad)\n" % (HEAVY,))
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "none", f"build_parser() imported: {out.stdout}"
    assert "[]" in out.stdout, f"a command module failed to import: {out.stdout}"  # no _Unavailable stand-ins


def test_help_of_every_command_imports_no_torch():
    from htd_refine.cli import COMMANDS

    code = ("import sys\nfrom htd_refine.cli import main\n"
            "for name in sys.argv[1:]:\n"
            "    try:\n        main([name, '--help'])\n    except SystemExit:\n        pass\n"
            "print('TORCH' if 'torch' in sys.modules else 'NOTORCH', file=sys.stderr)\n")
    out = subprocess.run([sys.executable, "-c", code, *[c for c, _, _ in COMMANDS]], env=_env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and out.stderr.strip().endswith("NOTORCH"), out.stderr[-2000:]


def _input(tmp_path: Path, n: int) -> Path:
    t = np.arange(n) / 30.0
    rng = np.random.default_rng(0)
    f = dict(global_orient=np.stack([np.pi + 0.05 * np.sin(t), 0.3 * t, 0.02 * np.cos(t)], -1),
             body_pose=0.1 * rng.standard_normal((n, 69)), transl=np.stack([0.5 * t, 0.1 + 0 * t, 3.0 + 0.2 * t], -1),
             R_w2c=np.tile(np.eye(3), (n, 1, 1)), t_w2c=np.zeros((n, 3)), fps=np.float64(30.0), family=np.str_("smpl"),
             K=np.tile(np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]), (n, 1, 1)),
             image_size=np.array([1280, 720]), kp2d=np.full((n, 17, 2), 300.0), kp2d_conf=np.full((n, 17), 0.9))
    p = tmp_path / "in.npz"
    np.savez(p, **f)
    return p


def _interrupt(argv, when, tmp_path):
    """Start ``python -m htd_refine ARGV``; send SIGINT after ``when`` seconds or once stderr shows ``when``."""
    p = subprocess.Popen([sys.executable, "-m", "htd_refine", *map(str, argv)], env=_env(), cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    lines, seen = [], threading.Event()

    def read():
        for line in p.stderr:
            lines.append(line)
            if isinstance(when, str) and when in line:
                seen.set()
    th = threading.Thread(target=read, daemon=True)
    th.start()
    if isinstance(when, str):
        assert seen.wait(300), "".join(lines)
    else:
        time.sleep(when)
    assert p.poll() is None, f"finished before the signal: {''.join(lines)}"
    p.send_signal(signal.SIGINT)
    rc = p.wait(timeout=120)
    th.join(10)
    return rc, "".join(lines)


@pytest.mark.parametrize("when", [0.5, 2.0, "refine (adam)"], ids=["0.5s", "2s", "mid-solve"])
def test_sigint_at_any_time_exits_130_without_traceback(tmp_path, when):
    src = _input(tmp_path, 120)
    before = src.read_bytes()
    out = tmp_path / "o.npz"
    rc, err = _interrupt(["refine", src, "-o", out, "--cues", "none", "--solver", "adam", "--iters", "200000",
                          "--report", tmp_path / "r.json"], when, tmp_path)
    assert "Traceback" not in err, err
    # 130 from main()'s handler; -SIGINT only if the signal came before Python itself had started
    assert rc == 130 or (when == 0.5 and rc == -signal.SIGINT), (rc, err)
    if rc == 130:
        assert err.strip().splitlines()[-1] == "interrupted", err
    assert src.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["in.npz"], list(tmp_path.iterdir())


def test_refine_run_imports_neither_scipy_ndimage_nor_scipy_linalg(tmp_path):
    """Start-up (issue 22): a whole `refine` run (PVA-Net cues from the keypoints, the LM solve, the contact IK,
    writing) loads neither scipy.ndimage (core.gauss smooths in NumPy) nor scipy.linalg's __init__ (core.lapack
    loads the BLAS/LAPACK wrappers alone), nor torch._dynamo."""
    from htd_refine.body import SkeletonBody
    from htd_refine.detect.keypoints import project_coco17
    from htd_refine.io.npz import save_sequence_npz
    from tests.helpers.walks import make_walk

    seq = make_walk(90, pose_noise=0.03)  # HMR-like jitter; the keypoints are the clean walk's (+ 2 px)
    kp = project_coco17(make_walk(90), SkeletonBody("smpl"))
    kp = (kp + 2.0 * np.random.default_rng(0).normal(size=kp.shape)).astype(np.float32)
    src = tmp_path / "walk.npz"
    save_sequence_npz(src, seq.replace(kp2d=kp, kp2d_conf=np.full(kp.shape[:2], 0.9, np.float32)))
    code = ("import sys\nfrom htd_refine.cli import main\n"
            f"rc = main(['refine', {str(src)!r}, '-o', {str(tmp_path / 'out.npz')!r}, '--quiet'])\n"
            "bad = [m for m in ('scipy.ndimage', 'scipy.linalg', 'torch._dynamo') if m in sys.modules]\n"
            "print(rc, 'fblas' if 'scipy.linalg._fblas' in sys.modules else 'nofblas', ','.join(bad) or 'none')\n")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-3:] == ["0", "fblas", "none"], out.stdout[-2000:]


@pytest.mark.parametrize("preset,expected", [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_torch_commands_load_openmp_with_passive_waiting_unless_set(tmp_path, preset, expected):
    """OpenMP's idle threads sleep (OMP_WAIT_POLICY=PASSIVE, set before torch loads its runtime) unless the caller
    chose a policy; a torch-free command leaves the environment alone."""
    env = _env()
    env.pop("OMP_WAIT_POLICY", None)
    if preset:
        env["OMP_WAIT_POLICY"] = preset
    code = ("import os, sys\nfrom htd_refine.cli import main\n"
            f"rc = main(['refine', {str(tmp_path / 'missing.npz')!r}, '-o', {str(tmp_path / 'o.npz')!r}])\n"
            "print(rc, os.environ.get('OMP_WAIT_POLICY', 'unset'), 'torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-3:] == ["2", expected, "True"], out.stdout
    bvh = str(tmp_path / "o.bvh")
    code = ("import os\nfrom htd_refine.cli import main\n"
            f"rc = main(['export', {str(tmp_path / 'missing.npz')!r}, '--to', 'bvh', '-o', {bvh!r}])\n"
            "print(rc, os.environ.get('OMP_WAIT_POLICY', 'unset'))\n")
    out = subprocess.run([sys.executable, "-c", code],
                         env={k: v for k, v in env.items() if k != "OMP_WAIT_POLICY"}, capture_output=True,
                         text=True, timeout=120)
    assert out.stdout.split()[-2:] == ["2", "unset"], out.stdout[-500:] + out.stderr[-500:]
