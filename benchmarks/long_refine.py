"""Any length: `htd-refine refine` end to end on long inputs, windowed vs whole-sequence, first run.

    PYTHONPATH=src python benchmarks/long_refine.py --e2e 1000 108000 --keep /tmp/hour   # time, RSS, ms/frame
    PYTHONPATH=src python benchmarks/long_refine.py --compare 10000                     # --window off vs auto
    PYTHONPATH=src python benchmarks/long_refine.py --first-run                          # after a fresh install
    PYTHONPATH=src python benchmarks/long_refine.py --pipeline /tmp/hour/108000          # render/view/export

Input: a synthetic walk on a circle (radius 12 m, 1.1 m/s, the gait of tests/optim/test_refine.py's
walk) filmed by a camera moving with the person 4 m outside the circle, so an hour stays within
16 m of the origin (float32 positions keep their 0.1 mm). The initialization has HMR-like white
noise (0.03 rad pose, 0.02 rad orientation, 1.5 cm root); the 2D keypoints are the clean
motion's projection plus 2 px of noise, confidence 0.9, so `refine` runs the shipped PVA-Net
on them (`--cues auto`), the LM solver and the contact post-processing, with default options.

Every run is a subprocess under ``/usr/bin/time``: wall seconds (process start to written npz),
CPU seconds (user + system), peak RSS of the whole process. The machine's 1-minute load is
printed with each figure (this project's machine is a shared 2-core container).

``--compare N`` refines the same N-frame input with ``--window off`` and with the default
(windows of 1,000) and prints MPJAE, WA-MPJPE, FS (and the other benchmark metrics) of both
against the clean motion, their relative differences, and the jitter at window seams over the
jitter inside windows (a seam sample is a third difference that straddles a window's first
committed frame), for the windowed and the whole-sequence output at the same frames.

``--startup`` times the refine path's imports after ``import torch`` in fresh interpreters (the
minimum of three), and again with ``import roma`` added (what the library imported before).

``--first-run`` copies ``src/`` to a fresh folder (no bytecode) and times a 1,000-frame refine
there twice: the first run compiles every module (as the first run after ``pip install`` does),
the second is warm.

``--batch N`` writes three N-frame inputs and runs ``htd-refine batch`` on them straight, then again
interrupted by SIGINT (Ctrl-C) while its second item runs and resumed with the same command, and
checks that every array of every output equals the straight run's.

``--pipeline DIR`` runs ``view`` and ``export --to bvh`` on ``DIR/refined.npz`` (what ``--e2e N --keep
DIR`` left in ``DIR/N/``) and ``render`` on its last 300 frames (``--range``; rendering all of an hour
takes hours at ~90 ms of CPU per frame), and with ``--reference DIR2`` the same render page of a short
clip, for the per-frame cost.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))  # tests.helpers


def _look_at(C, target):
    z = target - C
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.broadcast_to(np.array([0.0, -1.0, 0.0]), z.shape)
    x = np.cross(y, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack((x, y, z), axis=1)  # rows x, y, z: world -> camera


def circle_walk(T: int, fps: float = 30.0, seed: int = 0, noise: bool = False):
    """(MotionSequence) the walk on a circle; ``noise``: HMR-like white noise on pose, orientation, root."""
    from htd_refine.sequence import MotionSequence
    from tests.helpers.walks import make_walk  # the gait

    base = make_walk(T, fps, seed=seed, pose_noise=0.03 if noise else 0.0)
    t = np.arange(T) / fps
    radius, speed = 12.0, 1.1
    w = speed / radius
    ph = w * t
    yaw = -ph + 0.1 * np.sin(2 * math.pi * 0.15 * t)
    go = np.zeros((T, 3))
    go[:, 1] = (yaw + math.pi) % (2 * math.pi) - math.pi
    ph2 = 2 * math.pi * 0.9 * t
    transl = np.stack((radius * np.cos(ph), 0.03 * np.cos(2 * ph2) + 0.05, radius * np.sin(ph)), -1)
    if noise:
        rng = np.random.default_rng(seed + 1)
        go = go + 0.02 * rng.normal(size=go.shape)
        transl = transl + 0.015 * rng.normal(size=transl.shape)
    rc = radius + 4.0 + 0.3 * np.sin(2 * math.pi * 0.2 * t)
    C = np.stack((rc * np.cos(ph - 0.15), 1.4 + 0.1 * np.sin(2 * math.pi * 0.3 * t), rc * np.sin(ph - 0.15)), -1)
    target = np.stack((radius * np.cos(ph), np.full(T, 0.9), radius * np.sin(ph)), -1)
    R = _look_at(C, target)
    tc = -np.einsum("tij,tj->ti", R, C)
    f32 = lambda x: np.asarray(x, np.float32)  # noqa: E731
    return MotionSequence(global_orient=f32(go), body_pose=base.body_pose, transl=f32(transl), R_w2c=f32(R),
                          t_w2c=f32(tc), K=base.K, fps=fps, family="smpl", image_size=(1920, 1080))


def write_inputs(T: int, folder: Path, seed: int = 0) -> tuple[Path, Path]:
    """Write the noisy input (with 2D keypoints) and the clean motion (ground truth) as npz; returns both paths."""
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.detect.keypoints import project_coco17
    from htd_refine.io.npz import save_sequence_npz

    folder.mkdir(parents=True, exist_ok=True)
    clean, noisy = circle_walk(T, seed=seed), circle_walk(T, seed=seed, noise=True)
    body = SkeletonBody("smpl")
    kp = project_coco17(clean, body) + 2.0 * np.random.default_rng(seed + 2).normal(size=(T, 17, 2))
    src, gt = folder / "input.npz", folder / "gt.npz"
    save_sequence_npz(src, noisy.replace(kp2d=kp.astype(np.float32), kp2d_conf=np.full((T, 17), 0.9, np.float32)))
    o = pose_sequence(body, clean)
    save_sequence_npz(gt, clean, joints_world=o.joints.numpy(), feet_world=o.feet.numpy())
    return src, gt


def timed(cmd: list, env_extra: dict | None = None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1", **(env_extra or {})}
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(["/usr/bin/time", "-f", "%U %S %M %R"] + cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    user, sys_, maxrss, faults = proc.stderr.strip().splitlines()[-1].split()
    return {
        "wall_s": round(wall, 2),
        "cpu_s": round(float(user) + float(sys_), 2),
        "sys_s": round(float(sys_), 2),
        "minor_faults": int(faults),
        "peak_rss_mb": round(int(maxrss) / 1024, 1),
        "load_before": round(load0, 2),
        "load_after": round(os.getloadavg()[0], 2),
        "stdout": proc.stdout,
    }


def refine_cmd(
    src: Path, out: Path, window: str, threads: str, report: Path | None = None, python: str = sys.executable
):
    cmd = [python, "-m", "htd_refine", "refine", str(src), "-o", str(out), "--threads", str(threads), "--quiet",
           "--window", window]
    return cmd + (["--report", str(report)] if report else [])


def _machine() -> str:
    import platform

    import torch

    return f"{os.cpu_count()}-core {platform.machine()} CPU, torch {torch.__version__}"


def run_e2e(frames: list, window: str, threads: str, keep: Path | None) -> list:
    rows = []
    for T in frames:
        with tempfile.TemporaryDirectory() as tmp:
            folder = (keep / str(T)) if keep else Path(tmp)
            src, _ = write_inputs(T, folder)
            out = folder / "refined.npz"
            r = timed(refine_cmd(src, out, window, threads, folder / "report.json"))
            rep = json.loads((folder / "report.json").read_text())
            r.update(frames=T, window=window, threads=threads, ms_per_frame_wall=round(1e3 * r["wall_s"] / T, 3),
                     ms_per_frame_cpu=round(1e3 * r["cpu_s"] / T, 3), windows=rep.get("solver", {}).get("windows", 1))
            r.pop("stdout")
            rows.append(r)
            print(f"htd-refine refine, {T:,} frames (--window {window}, {r['windows']} window(s), {threads} "
                  "thread(s)): "
                  f"{r['wall_s']} s wall, {r['cpu_s']} s CPU, {r['ms_per_frame_wall']} ms/frame wall, "
                  f"{r['ms_per_frame_cpu']} ms/frame CPU, peak RSS {r['peak_rss_mb']} MB; load {r['load_before']} -> "
                  f"{r['load_after']}", flush=True)
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        print(f"ms/frame {b['frames']:,} / {a['frames']:,}: wall "
              f"{b['ms_per_frame_wall'] / a['ms_per_frame_wall']:.3f}, "
              f"CPU {b['ms_per_frame_cpu'] / a['ms_per_frame_cpu']:.3f}", flush=True)
    return rows


def _metrics(pred_npz: Path, gt_npz: Path, fps: float) -> tuple[dict, np.ndarray]:
    from htd_refine.metrics.summary import evaluate_motion

    p, g = np.load(pred_npz), np.load(gt_npz)
    pred = {k: p[k] for k in ("joints_world", "feet_world", "R_w2c", "t_w2c")}
    gt = {k: g[k] for k in ("joints_world", "feet_world", "R_w2c", "t_w2c")}
    return evaluate_motion(pred, gt, fps=fps).metrics, p["joints_world"]


def run_compare(T: int, threads: str) -> dict:
    from htd_refine.metrics.motion import jitter
    from htd_refine.optim.windowed import DEFAULT_CONTEXT, DEFAULT_LOOKAHEAD, plan_windows, window_size

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        src, gt = write_inputs(T, folder)
        res, joints = {}, {}
        for window in ("off", "auto"):
            out = folder / f"refined_{window}.npz"
            r = timed(refine_cmd(src, out, window, threads))
            r.pop("stdout")
            res[window] = {"run": r}
            res[window]["metrics"], joints[window] = _metrics(out, gt, 30.0)
            print(f"--window {window}: {r['wall_s']} s wall, {r['cpu_s']} s CPU, peak RSS {r['peak_rss_mb']} MB, "
                  f"load {r['load_before']} -> {r['load_after']}", flush=True)
    n = window_size(T, "auto")
    plan = plan_windows(T, n, DEFAULT_LOOKAHEAD, DEFAULT_CONTEXT)
    mask = np.zeros(T - 3, bool)
    for s in plan.commit[1:]:
        mask[max(0, s - 3):s] = True
    seams = {}
    for window in ("off", "auto"):
        pj = jitter(joints[window], 30.0, per_frame=True)
        seams[window] = float(pj[mask].mean() / pj[~mask].mean())
    keys = ["mpjae", "wa_mpjpe", "fs", "jitter", "mpjve", "w_mpjpe", "pa_mpjpe"]
    print(f"\n{T:,} frames, windows of {n} (+{DEFAULT_CONTEXT} pinned, +{DEFAULT_LOOKAHEAD} look-ahead), {len(plan)} "
          f"windows; {_machine()}, {threads} thread(s)")
    print("| metric | whole (--window off) | windowed (auto) | difference |\n|---|---|---|---|")
    for k in keys:
        a, b = res["off"]["metrics"][k], res["auto"]["metrics"][k]
        print(f"| {k} | {a:.4f} | {b:.4f} | {100 * (b - a) / a:+.3f} % |")
    print(f"| seam jitter / interior jitter | {seams['off']:.4f} | {seams['auto']:.4f} | |")
    print(f"| peak RSS (MB) | {res['off']['run']['peak_rss_mb']} | {res['auto']['run']['peak_rss_mb']} | |")
    print(f"| wall / CPU (s) | {res['off']['run']['wall_s']} / {res['off']['run']['cpu_s']} | "
          f"{res['auto']['run']['wall_s']} / {res['auto']['run']['cpu_s']} | |", flush=True)
    return {"frames": T, "window": n, "results": res, "seam_over_interior": seams}


def run_first(threads: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        fresh = folder / "site"
        shutil.copytree(ROOT / "src" / "htd_refine", fresh / "htd_refine",
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        src, _ = write_inputs(1000, folder / "in")
        rows = []
        for i in range(2):
            # PYTHONDONTWRITEBYTECODE emptied (this container sets it): the first run writes the bytecode the
            # second reads, as after an install that did not compile the package
            r = timed(refine_cmd(src, folder / f"o{i}.npz", "auto", threads),
                      {"PYTHONPATH": str(fresh), "PYTHONDONTWRITEBYTECODE": ""})
            r.pop("stdout")
            rows.append(r)
        cached = len(list(fresh.rglob("*.pyc")))
        print(
            f"htd-refine refine, 1,000 frames, {threads} thread(s), fresh copy of src/ (no bytecode; the first run "
            f"wrote {cached} .pyc files): first run "
            f"{rows[0]['wall_s']} s wall / {rows[0]['cpu_s']} s CPU, second {rows[1]['wall_s']} s / {rows[1]['cpu_s']} "
            "s; "
            f"peak RSS {rows[1]['peak_rss_mb']} MB; load {rows[0]['load_before']} -> {rows[1]['load_after']}",
            flush=True,
        )
        return {"first": rows[0], "second": rows[1]}


def run_pipeline(folder: Path, render_frames: int = 300, reference: Path | None = None) -> dict:
    """view, export --to bvh and a page of render (the last ``render_frames`` frames) on DIR/refined.npz;
    with ``reference`` (a short clip's folder), the same render page there for the per-frame cost."""
    ref = folder / "refined.npz"
    with np.load(ref) as z:
        T = int(z["transl"].shape[0])
    steps = {
        "view": [sys.executable, "-m", "htd_refine", "view", str(ref), "--input", str(folder / "input.npz"), "-o",
                 str(folder / "view.html")],
        "export --to bvh": [sys.executable, "-m", "htd_refine", "export", str(ref), "--to", "bvh", "-o",
                            str(folder / "out.bvh")],
        f"render --range {T - render_frames}: ({render_frames} frames)": [
            sys.executable, "-m", "htd_refine", "render", str(ref), "--input", str(folder / "input.npz"), "-o",
            str(folder / "render.mp4"), "--range", f"{T - render_frames}:", "--quiet"],
    }
    if reference is not None:
        with np.load(reference / "refined.npz") as z:
            Tr = int(z["transl"].shape[0])
        steps[f"reference clip ({Tr} frames): render --range {Tr - render_frames}:"] = [
            sys.executable,
            "-m",
            "htd_refine",
            "render",
            str(reference / "refined.npz"),
            "--input",
            str(reference / "input.npz"),
            "-o",
            str(reference / "render.mp4"),
            "--range",
            f"{Tr - render_frames}:",
            "--quiet",
        ]
    out = {}
    for name, cmd in steps.items():
        r = timed(cmd)
        line = r.pop("stdout").strip().splitlines()
        r["says"] = line[-1] if line else ""
        out[name] = r
        print(f"{name} on {T:,} frames: {r['wall_s']} s wall, {r['cpu_s']} s CPU, peak RSS {r['peak_rss_mb']} MB; load "
              f"{r['load_before']} -> {r['load_after']}\n    {r['says']}", flush=True)
    return out


def run_browser(html: Path) -> dict:
    """Open a view.html in headless Chromium (as tests/viz/test_html_browser.py does): seconds to ready, frames,
    last label."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for f in ("--headless=new", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1000,760"):
        opts.add_argument(f)
    opts.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        t0 = time.perf_counter()
        d.get(Path(html).resolve().as_uri())
        while d.execute_script("return document.body.dataset.ready") != "1" and time.perf_counter() - t0 < 300:
            time.sleep(0.2)
        ready = time.perf_counter() - t0
        n = d.execute_script("return viewer.numFrames")
        d.execute_script("viewer.setFrame(viewer.numFrames - 1)")
        time.sleep(1.0)
        label = d.find_element("id", "frameLabel").text
        severe = [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]
    finally:
        d.quit()
    print(f"{html} in headless Chromium: ready after {ready:.1f} s, {n} timeline frames, last frame label '{label}', "
          f"{len(severe)} console errors; load {os.getloadavg()[0]:.1f}", flush=True)
    return {"ready_s": ready, "frames": n, "label": label, "errors": len(severe)}


def _same_npz(a: Path, b: Path) -> bool:
    with np.load(a) as x, np.load(b) as y:
        return sorted(x.files) == sorted(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files)


def run_batch(T: int, threads: str, interrupt_after_s: float = 0.0) -> dict:
    """Three T-frame inputs through `htd-refine batch`: once straight, once interrupted (SIGINT while the
    second item runs) and resumed; every output array must be identical."""
    import signal

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        srcs = []
        for i in range(3):
            src, _ = write_inputs(T, folder / f"in{i}", seed=i)
            srcs.append(str(src))
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1"}
        base = [sys.executable, "-m", "htd_refine", "batch", *srcs, "--workers", "1", "--threads", str(threads)]
        ref = timed(base + ["-o", str(folder / "ref")])
        print(f"batch, 3 x {T:,} frames, straight: {ref['wall_s']} s wall, {ref['cpu_s']} s CPU, peak RSS "
              f"{ref['peak_rss_mb']} MB; load {ref['load_before']} -> {ref['load_after']}", flush=True)
        out = folder / "res"
        # SIGINT back to its default in the child: a job started in the background (nohup ... &) ignores
        # it, and Python then installs no KeyboardInterrupt handler
        proc = subprocess.Popen(
            base + ["-o", str(out)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        t0 = time.perf_counter()
        while proc.poll() is None and len(list(out.glob("*.npz"))) < 1:
            time.sleep(0.5)
        time.sleep(interrupt_after_s)  # into the second item
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate()
        done_before = sorted(p.name for p in out.glob("*.npz"))
        t_int = time.perf_counter() - t0
        if proc.returncode == 0 or len(done_before) >= 3:
            raise SystemExit(f"the batch was not interrupted (exit {proc.returncode}, {len(done_before)} outputs)")
        print(
            f"interrupted after {t_int:.1f} s (exit {proc.returncode}) with {len(done_before)} of 3 outputs: "
            f"{done_before}; temporaries left: {sorted(p.name for p in out.iterdir() if '.tmp' in p.name)}",
            flush=True,
        )
        res = timed(base + ["-o", str(out)])
        names = sorted(p.name for p in (folder / "ref").glob("*.npz"))
        same = [n for n in names if _same_npz(folder / "ref" / n, out / n)]
        print(f"resumed: {res['wall_s']} s wall; outputs identical to the straight run: {len(same)} of {len(names)} "
              f"({'every array equal' if len(same) == len(names) == 3 else 'DIFFERENT'})", flush=True)
        return {"frames": T, "straight": {k: v for k, v in ref.items() if k != "stdout"}, "interrupt_s": t_int,
                "exit_on_interrupt": proc.returncode, "done_before_interrupt": done_before,
                "resume": {k: v for k, v in res.items() if k != "stdout"}, "identical": len(same) == len(names) == 3}


STARTUP_MODULES = (
    "htd_refine.commands.refine, htd_refine.optim.windowed, htd_refine.cues.predict, htd_refine.io.readers"
)


def run_startup(repeats: int = 3) -> dict:
    """Import time of the refine path (min of ``repeats`` fresh interpreters), with and without ``import roma``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "OMP_NUM_THREADS": "1"}
    probe = ("import sys, time; t = time.perf_counter(); import torch; t1 = time.perf_counter(); {extra}import {mods}; "
             "t2 = time.perf_counter(); print(t1 - t, t2 - t1, int('torch._dynamo' in sys.modules), "
             "int('roma' in sys.modules), int('scipy.spatial' in sys.modules))")
    out = {}
    for name, extra in (("refine path", ""), ("refine path + import roma", "import roma; ")):
        best = None
        for _ in range(repeats):
            r = subprocess.run([sys.executable, "-c", probe.format(extra=extra, mods=STARTUP_MODULES)], env=env,
                               capture_output=True, text=True, check=True).stdout.split()
            v = (float(r[0]), float(r[1]), bool(int(r[2])), bool(int(r[3])), bool(int(r[4])))
            best = v if best is None or v[1] < best[1] else best
        out[name] = {
            "torch_s": round(best[0], 3),
            "after_torch_s": round(best[1], 3),
            "dynamo": best[2],
            "roma": best[3],
            "scipy_spatial": best[4],
        }
        print(f"{name}: import torch {best[0]:.2f} s, then htd-refine's refine path {best[1]:.2f} s; torch._dynamo "
              f"{'imported' if best[2] else 'not imported'}, scipy.spatial {'imported' if best[4] else 'not imported'} "
              f"(min of {repeats}; load {os.getloadavg()[0]:.1f})", flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--e2e", type=int, nargs="+", metavar="FRAMES")
    p.add_argument("--window", default="auto")
    p.add_argument("--compare", type=int, metavar="FRAMES")
    p.add_argument("--first-run", action="store_true")
    p.add_argument("--browser", type=Path, metavar="HTML", help="open a view.html in headless Chromium")
    p.add_argument("--startup", action="store_true", help="import time of the refine path, with and without roma")
    p.add_argument("--pipeline", type=Path, metavar="DIR")
    p.add_argument(
        "--reference", type=Path, metavar="DIR", help="--pipeline: a short clip's folder for the render cost"
    )
    p.add_argument("--batch", type=int, metavar="FRAMES", help="three FRAMES-frame inputs: batch interrupted and "
                                                               "resumed")
    p.add_argument("--threads", default="1", help="the CLI's --threads: N or auto (refine's default)")
    p.add_argument("--keep", type=Path, metavar="DIR", help="--e2e: keep inputs and outputs in DIR/FRAMES/")
    p.add_argument("--json", metavar="PATH")
    args = p.parse_args(argv)
    print(f"machine: {_machine()}; load {os.getloadavg()}", flush=True)
    results = {}
    if args.e2e:
        results["e2e"] = run_e2e(args.e2e, args.window, args.threads, args.keep)
    if args.compare:
        results["compare"] = run_compare(args.compare, args.threads)
    if args.startup:
        results["startup"] = run_startup()
    if args.browser:
        results["browser"] = run_browser(args.browser)
    if args.first_run:
        results["first_run"] = run_first(args.threads)
    if args.batch:
        results["batch"] = run_batch(args.batch, args.threads, interrupt_after_s=5.0)
    if args.pipeline:
        results["pipeline"] = run_pipeline(args.pipeline, reference=args.reference)
    if args.json:
        from htd_refine.io.atomic import save_json

        save_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
