#!/usr/bin/env python3
"""Fingerprint of what the CLI writes, to show that a refactor changes no output (issue 23).

Runs, through ``python -m htd_refine`` only (so it works before and after any internal move):

* ``demo`` (render included);
* ``refine`` with default options on both real GVHMR demos in ``../shared/data/hmr_outputs``
  (skipped with a note when they are missing), with ``--report``;
* ``bench --quick --seed 0 --json``;
* ``batch`` of two inputs (the demo's init and a GVHMR-like demo's init);
* ``refine --track all`` on a two-person TRAM folder made from the demo's init.

Inputs are made once into ``--inputs`` (kept, so the same files are used before and after) and every
output is hashed: npz files per array (name, dtype, shape, bytes) and as bytes, JSON files with timing,
machine and version fields removed, everything else as bytes. ``--compare OLD.json`` prints what differs
and exits 1 when anything does.

Usage:
  python scripts/layout_fingerprint.py --inputs /tmp/fp_inputs --out /tmp/fp_new --json new.json [--compare old.json]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("HTD_REFINE_DATA", ROOT.parent / "shared" / "data"))
# Fields that hold wall-clock time, the machine or versions: they differ run to run and say nothing of the result.
VOLATILE = ("seconds", "time", "elapsed", "wall", "machine", "version", "date", "host", "cpu", "load", "timing",
            "started", "finished", "pid", "duration", "ms_per", "_s")


def cli(*args, cwd=None) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-m", "htd_refine", *map(str, args)]
    print("+", " ".join(cmd[2:]), flush=True)
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"failed ({r.returncode}): {' '.join(cmd)}\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}")


def make_two_people(init_npz: Path, folder: Path) -> None:
    """A TRAM folder (camera.npy + hps/hps_track_k.npy): the demo's person and a second one, entering at frame 20."""
    from scipy.spatial.transform import Rotation

    from htd_refine.body import make_body
    from htd_refine.io.npz import load_sequence_npz
    try:  # issue 23 moved it from io.validate to body.betas; the script runs before and after
        from htd_refine.body.betas import rest_pelvis
    except ImportError:
        from htd_refine.io.validate import rest_pelvis  # type: ignore

    A = load_sequence_npz(init_npz)
    T = min(60, A.num_frames)
    sl_a, sl_b = slice(0, T), slice(20, T)
    R = np.asarray(A.R_w2c, np.float64)[:T]
    t = np.asarray(A.t_w2c, np.float64)[:T]
    K = np.asarray(A.K, np.float64)
    K = K[0] if K.ndim == 3 else K
    Rc2w = np.transpose(R, (0, 2, 1))
    (folder / "hps").mkdir(parents=True)
    np.save(folder / "camera.npy", {"world_cam_R": Rc2w, "world_cam_T": -np.einsum("tij,tj->ti", Rc2w, t),
                                    "img_focal": K[0, 0], "img_center": K[:2, 2]}, allow_pickle=True)
    J0 = rest_pelvis(make_body(), None)
    for k, (sl, shift) in enumerate(((sl_a, 0.0), (sl_b, 1.0))):
        fr = np.arange(sl.start, sl.stop)
        go = np.asarray(A.global_orient, np.float64)[sl]
        bp = np.asarray(A.body_pose, np.float64)[sl]
        tr = np.asarray(A.transl, np.float64)[sl] + np.array([shift, 0.0, 0.0])
        nb = bp.shape[1] // 3
        rot = np.tile(np.eye(3), (len(fr), 24, 1, 1))
        rot[:, 0] = R[fr] @ Rotation.from_rotvec(go).as_matrix()
        rot[:, 1:1 + nb] = Rotation.from_rotvec(bp.reshape(-1, 3)).as_matrix().reshape(-1, nb, 3, 3)
        tr_c = np.einsum("tij,tj->ti", R[fr], tr + J0) + t[fr] - J0
        np.save(folder / "hps" / f"hps_track_{k}.npy", {"pred_rotmat": rot, "pred_shape": np.zeros((len(fr), 10)),
                                                       "pred_trans": tr_c[:, None], "frame": fr}, allow_pickle=True)


def make_inputs(inputs: Path) -> None:
    if (inputs / "DONE").exists():
        return
    if inputs.exists():
        shutil.rmtree(inputs)
    inputs.mkdir(parents=True)
    cli("demo", "--out", inputs / "demo_tram", "--frames", "120", "--no-render")
    cli("demo", "--out", inputs / "demo_gvhmr", "--frames", "90", "--init", "gvhmr", "--scene", "static",
        "--no-render", "--seed", "1")
    (inputs / "batch").mkdir()
    shutil.copy(inputs / "demo_tram" / "init.npz", inputs / "batch" / "a.npz")
    shutil.copy(inputs / "demo_gvhmr" / "init.npz", inputs / "batch" / "b.npz")
    make_two_people(inputs / "demo_tram" / "init.npz", inputs / "people")
    (inputs / "DONE").write_text("ok\n")


def strip_volatile(x):
    if isinstance(x, dict):
        return {k: strip_volatile(v) for k, v in sorted(x.items())
                if not any(w in str(k).lower() for w in VOLATILE)}
    if isinstance(x, list):
        return [strip_volatile(v) for v in x]
    return x


def npz_arrays_hash(path: Path) -> str:
    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as z:
        for k in sorted(z.files):
            a = z[k]
            h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def file_hash(path: Path, out_dir: Path) -> dict:
    raw = path.read_bytes()
    out = {"bytes": hashlib.sha256(raw).hexdigest()[:16]}
    if path.suffix == ".npz" and zipfile.is_zipfile(path):
        out["arrays"] = npz_arrays_hash(path)
    elif path.suffix in (".json", ".jsonl"):
        # Output paths (the batch manifest, the bench command line) name the output folder: not a result.
        raw = raw.replace(str(out_dir.resolve()).encode(), b"OUT").replace(str(out_dir).encode(), b"OUT")
        if path.suffix == ".json":
            docs = [json.loads(raw)]
        else:
            docs = sorted((json.loads(line) for line in raw.decode().splitlines() if line.strip()),
                          key=lambda d: json.dumps(strip_volatile(d), sort_keys=True))
        norm = json.dumps([strip_volatile(d) for d in docs], sort_keys=True).encode()
        out["content"] = hashlib.sha256(norm).hexdigest()[:16]
    return out


def hash_all(out: Path) -> dict:
    return {str(p.relative_to(out)): file_hash(p, out) for p in sorted(out.rglob("*")) if p.is_file()}


def run_all(inputs: Path, out: Path) -> dict:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cli("demo", "--out", out / "demo")
    for name in ("gvhmr_demo1", "gvhmr_demo2"):
        src = DATA / "hmr_outputs" / name / "hmr4d_results.pt"
        if src.exists():
            cli("refine", src, "-o", out / f"{name}.npz", "--report", out / f"{name}.report.json", "--quiet")
        else:
            print(f"note: {src} missing, {name} not fingerprinted", flush=True)
    mocap = DATA / "mocap"
    if mocap.is_dir():
        cli("bench", "--mocap", mocap, "--quick", "--seed", "0", "--json", out / "bench_quick.json")
    else:
        print(f"note: {mocap} missing, bench not fingerprinted", flush=True)
    cli(
        "batch",
        inputs / "batch" / "a.npz",
        inputs / "batch" / "b.npz",
        "-o",
        out / "batch",
        "--workers",
        "1",
        "--quiet",
    )
    cli("refine", inputs / "people", "--track", "all", "-o", out / "people.npz", "--report", out / "people.report.json",
        "--quiet")
    return hash_all(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=Path, required=True, help="folder of the inputs (made once, then reused)")
    ap.add_argument("--out", type=Path, required=True, help="folder for the outputs (emptied first)")
    ap.add_argument("--json", type=Path, required=True, help="where to write the fingerprint")
    ap.add_argument("--compare", type=Path, default=None, help="an earlier fingerprint to compare with")
    ap.add_argument("--hash-only", action="store_true", help="hash an existing --out folder, run nothing")
    args = ap.parse_args(argv)
    if args.hash_only:
        fp = hash_all(args.out)
    else:
        make_inputs(args.inputs)
        fp = run_all(args.inputs, args.out)
    args.json.write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
    for k, v in fp.items():
        print(f"{k:40s} " + " ".join(f"{a}={b}" for a, b in v.items()))
    if args.compare is None:
        return 0
    old = json.loads(args.compare.read_text())
    bad = 0
    for k in sorted(set(old) | set(fp)):
        a, b = old.get(k), fp.get(k)
        if a is None or b is None:
            print(f"DIFF {k}: only in {'new' if a is None else 'old'}")
            bad += 1
            continue
        # npz: arrays decide (zip timestamps may differ); json: content decides; other files: bytes.
        key = "arrays" if "arrays" in a else "content" if "content" in a else "bytes"
        if a.get(key) != b.get(key):
            print(f"DIFF {k}: {key} {a.get(key)} -> {b.get(key)}")
            bad += 1
        elif a["bytes"] != b["bytes"]:
            print(f"same {k} ({key}), bytes differ {a['bytes']} -> {b['bytes']}")
    print("IDENTICAL" if bad == 0 else f"{bad} outputs differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
