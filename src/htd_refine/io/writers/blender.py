"""``export --to fbx|blend``: Blender's own FBX exporter and a Blender scene, through ``bpy`` or a Blender executable.

The motion is first written as a GLB (:mod:`.gltf`, one representation), then Blender imports it
and writes the FBX or the .blend (:mod:`.blender_scene`, a standalone script). Blender runs as

* the ``bpy`` module (``pip install -e ".[blender]"``: bpy 5.0, CPython 3.11, ~370 MB; it pins
  numpy 1.26, so install it in its own virtual environment, e.g. ``python -m venv --system-site-packages``),
  in a child process of the current interpreter, or
* a Python that has bpy (``--blender /path/to/venv/bin/python``), or
* a Blender executable (``--blender PATH``, else ``blender`` on PATH when bpy is absent):
  ``blender -b --factory-startup --python blender_scene.py -- JOB.json``.

Nothing is imported from bpy in this process. Scene frame of motion frame ``k`` = ``k`` + the
video frame of the first key (Blender's glTF importer keys ``time · fps``).
"""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ...core.errors import InputError

SCRIPT = Path(__file__).with_name("blender_scene.py")
EXTRA_HINT = (
    "pip install -e '.[blender]' (bpy 5.0, ~370 MB, CPython 3.11) or pass --blender PATH to a Blender executable"
)


def find_blender(blender=None):
    """("exe", path) for a Blender executable, ("bpy", python) for the bpy module, or None."""
    if blender:
        p = shutil.which(str(blender)) or (str(blender) if Path(blender).is_file() else None)
        if p is None:
            raise InputError(f"--blender {blender}: no such executable")
        return ("bpy", p) if Path(p).name.startswith("python") else ("exe", p)  # a Python with the bpy module
    if os.environ.get("HTD_REFINE_NO_BPY") != "1" and importlib.util.find_spec("bpy") is not None:
        return "bpy", sys.executable
    p = shutil.which("blender")
    return ("exe", p) if p else None


def gvhmr_video(input_path):
    """GVHMR's ``0_input_video.mp4`` beside (or in) the input, or None."""
    p = Path(input_path)
    for d in ((p,) if p.is_dir() else ()) + (p.parent,):
        v = d / "0_input_video.mp4"
        if v.is_file():
            return v
    return None


def check_scene_export(to: str, args):
    """Refuse, before any reading, what cannot be exported; return the video for a .blend (or None)."""
    if to == "glb":
        if getattr(args, "video", None):
            raise InputError("--video is for --to blend (a GLB holds no video)")
        return None
    if find_blender(getattr(args, "blender", None)) is None:
        raise InputError(f"--to {to} needs Blender: {EXTRA_HINT}")
    if to == "fbx":
        return None
    v = getattr(args, "video", None)
    if v:
        if not Path(v).is_file():
            raise InputError(f"--video {v}: no such file")
        return Path(v).resolve()
    found = gvhmr_video(args.input)
    return found.resolve() if found else None


def _env(kind: str) -> dict:
    """The child's environment. A Blender executable embeds its own Python, which finds its home from the
    first ``python3`` on PATH: this interpreter's folders (a virtual environment, pyenv) and PYTHON* variables
    are removed so that it does not pick up this Python's standard library."""
    env = dict(os.environ)
    if kind != "exe":
        return env
    here = {str(Path(p).resolve()) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    keep = [
        d
        for d in env.get("PATH", "").split(os.pathsep)
        if d and not any(str(Path(d).resolve()).startswith(h) for h in here) and ".pyenv" not in d
    ]
    env["PATH"] = os.pathsep.join(keep)
    for k in list(env):
        if k.startswith(("PYTHON", "PYENV", "VIRTUAL_ENV")):
            del env[k]
    return env


def export_with_blender(
    path, people, to: str, *, body=None, rig: str = "smpl", video=None, blender=None, timeout: float = 1800.0
) -> Path:
    """Write FBX or .blend of every person in ``people`` (atomically)."""
    from ..atomic import atomic_path
    from .gltf import camera_intrinsics, export_glb, frame_times

    backend = find_blender(blender)
    if backend is None:
        raise InputError(f"--to {to} needs Blender: {EXTRA_HINT}")
    lead = people[0]
    fps = float(lead.fps)
    times = np.concatenate([frame_times(p) for p in people])
    first, last = int(round(float(times.min()) * fps)), int(round(float(times.max()) * fps))
    K, size = camera_intrinsics(lead) if lead.K is not None else (np.eye(3)[None], (1920, 1080))
    Ks = K[0] if np.allclose(K, K[:1]) else K
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="htd-blender-") as td, atomic_path(path, suffix=path.suffix) as tmp:
        glb = Path(td) / "scene.glb"
        export_glb(glb, people, body=body, rig=rig)
        made = Path(td) / f"out.{to}"
        job = {
            "glb": str(glb),
            "out": str(made),
            "format": to,
            "fps": fps,
            "frame_start": first,
            "frame_end": last,
            "K": np.round(Ks, 6).tolist(),
            "image_size": list(size),
            "video": str(video) if video else None,
            "video_start": 0,
        }
        jp = Path(td) / "job.json"
        jp.write_text(json.dumps(job))
        kind, exe = backend
        cmd = (
            [exe, str(SCRIPT), str(jp)]
            if kind == "bpy"
            else [exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPT), "--", str(jp)]
        )
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=_env(kind))
        if r.returncode != 0 or not made.is_file() or made.stat().st_size == 0:
            tail = (r.stderr or r.stdout or "").strip().splitlines()[-5:]
            raise InputError(f"{path}: Blender ({exe}) failed: " + " | ".join(tail))
        shutil.copyfile(made, tmp)
    return path
