"""``view.html``: one self-contained file with three.js (vendored from npm, MIT) and the motion data inlined.

It opens offline from ``file://``: Chrome refuses ES-module imports from disk, so the
library text sits in inert ``<script type="text/plain">`` blocks and a small classic script
serves it to the module loader from ``blob:`` URLs through an import map (see
``viewer/viewer.html``). Nothing is fetched.

Data block (JSON, ``#htd-data``), world frame of :mod:`htd_refine.conventions` (y up, metres):

* ``fps``, ``numFrames`` F (timeline length), ``startFrame`` (video frame of timeline frame 0),
  ``frameStride`` (video frames per timeline frame: > 1 when a long motion was decimated, :data:`MAX_VIEW_FRAMES`);
* ``groundY``; ``parents``/``jointNames`` (SMPL 24); ``bones`` [[a, b, radius_m]]; ``headJoint``,
  ``neckJoint``, ``headRadius``; ``defaultJoint`` (plot);
* ``motions``: per motion ``label``, ``kind``, ``colour`` (#rrggbb), ``lookup`` (F: motion frame
  or -1), ``joints`` (T·24·3), ``coco`` (T·17·3), ``contact`` (T·8 of 0/1, locked),
  ``contactPts`` (T·8·3), ``uv`` (T·24·2, pixels in its video camera), ``feet`` (one line of feet
  metrics for the strip, :func:`feet_line`);
* ``camera``: ``lookup`` (F), ``centres`` (T·3), ``frustum`` (T·5·3: apex + 4 image corners at 0.4 m);
* ``imageSize`` (w, h), ``hasImage``; ``kp2d``: ``lookup``, ``points`` (T·17·2 px), ``conf`` (T·17) or null.
"""
from __future__ import annotations

import html
import json
import re
from importlib import resources
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from ..conventions import SMPL_JOINT_NAMES, SMPL_PARENTS
from ..io.atomic import atomic_path
from .scene import BONES, HEAD_JOINT, HEAD_RADIUS, NECK_JOINT, Motion, frame_lookup, ground_height, take_rows, timeline
from .scene import frame_range as frame_range_of

THREE_VERSION = "0.170.0"


def _asset(*parts: str) -> str:
    return resources.files("htd_refine.viz").joinpath(*parts).read_text(encoding="utf-8")


def _hex(c) -> str:
    return "#%02x%02x%02x" % tuple(int(v) for v in c[:3])


def _r(a: np.ndarray, nd: int = 4) -> list:
    """Flatten and round (mm-level for metres): keeps the file small and JSON finite."""
    a = np.asarray(a, np.float64).ravel()
    if not np.isfinite(a).all():
        raise ValueError("non-finite values in the viewer data")
    return np.round(a, nd).tolist()


def frustum_points(m: Motion, depth: float = 0.4) -> np.ndarray:
    """(T,5,3) world points: the video camera centre and its four image corners at ``depth`` metres."""
    w, h = m.image_size
    K = m.K
    px = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    rays = np.stack(((px[None, :, 0] - K[:, None, 0, 2]) / K[:, None, 0, 0],
                     (px[None, :, 1] - K[:, None, 1, 2]) / K[:, None, 1, 1], np.ones((len(K), 4))), -1)
    C = m.camera_centres()
    corners = C[:, None] + np.einsum("tji,tnj->tni", m.R_w2c, rays * depth)  # R^T (depth · ray)
    return np.concatenate((C[:, None], corners), axis=1)


#: ``view`` keeps at most this many timeline frames (5 minutes at 30 fps, 30-41 MB of HTML with
#: the initialization); a longer motion is decimated to every k-th frame (``frameStride``), and
#: ``view --range A:B`` pages through it at the full frame rate.
MAX_VIEW_FRAMES = 9000


def page_motions(motions: Sequence[Motion], max_frames: int = MAX_VIEW_FRAMES, frame_range=None):
    """(motions, stride): the video frames ``[a, b)`` of ``frame_range`` (None = all), decimated to every
    ``stride``-th frame when more than ``max_frames`` remain. The first frame shown keeps its number
    ``s``; the one ``i`` shown frames later is video frame ``s + i · stride`` and carries the number
    ``s + i``, and ``fps`` is divided by the stride (real time kept; the skinned body's key times,
    frame / fps, follow)."""
    if frame_range is not None:
        motions = frame_range_of(motions, *frame_range)
    start, stop = timeline(motions)
    k = max(1, -(-(stop - start) // max(1, int(max_frames))))
    if k == 1:
        return list(motions), 1
    out = []
    for m in motions:
        rows = np.flatnonzero((m.frames >= start) & (m.frames < stop) & ((m.frames - start) % k == 0))
        if rows.size:
            out.append(take_rows(m, rows, start + (m.frames[rows] - start) // k, m.fps / k))
    return out, k


def viewer_data(motions: Sequence[Motion], title: str = "htd-refine", joint: str = "left_ankle",
                max_frames: int = MAX_VIEW_FRAMES, frame_range=None) -> dict:
    """The JSON-able data block of the viewer (schema in the module docstring; ``frameStride``: see
    :func:`page_motions`)."""
    motions, stride = page_motions(motions, max_frames, frame_range)
    start, stop = timeline(motions)
    lead = motions[-1]
    out = {
        "title": title, "fps": float(lead.fps), "numFrames": int(stop - start),
        "startFrame": int(start), "frameStride": int(stride),
        "groundY": ground_height(motions), "parents": [max(p, 0) for p in SMPL_PARENTS],
        "jointNames": list(SMPL_JOINT_NAMES), "bones": [[a, b, r] for a, b, r in BONES],
        "headJoint": HEAD_JOINT, "neckJoint": NECK_JOINT, "headRadius": HEAD_RADIUS,
        "defaultJoint": SMPL_JOINT_NAMES.index(joint) if joint in SMPL_JOINT_NAMES else 7,
        "imageSize": list(lead.image_size), "hasImage": True, "motions": [],
    }
    for m in motions:
        uv, _ = m.project(m.joints)
        out["motions"].append({
            "label": m.label, "kind": m.kind, "colour": _hex(m.colour), "person": m.person,
            "lookup": frame_lookup(m, start, stop).tolist(),
            "joints": _r(m.joints), "coco": _r(m.coco17), "contact": m.contact.astype(int).ravel().tolist(),
            "contactPts": _r(m.contact_points), "uv": _r(np.clip(uv, -1e4, 1e4), 1),
            "feet": feet_line(m, motions),
        })
    out["camera"] = {"lookup": frame_lookup(lead, start, stop).tolist(), "centres": _r(lead.camera_centres()),
                     "frustum": _r(frustum_points(lead))}
    kp = next((m for m in reversed(motions) if m.kp2d is not None), None)
    out["kp2d"] = None if kp is None else {
        "lookup": frame_lookup(kp, start, stop).tolist(), "points": _r(kp.kp2d, 1),
        "conf": _r(kp.kp2d_conf if kp.kp2d_conf is not None else np.ones(kp.kp2d.shape[:2]), 3)}
    return out


def feet_line(m: Motion, motions: Sequence[Motion]) -> str:
    """One line of feet metrics for the strip (issue 21): against the GT if shown, else the initialization."""
    from ..metrics.feet import feet_metrics, fit_ground

    ref = next((r for r in motions if r.kind == "gt" and r.person == m.person), None) or \
        next((r for r in motions if r.kind == "init" and r.person == m.person), m)
    if ref.num_frames != m.num_frames:
        ref = m
    try:
        g = fit_ground(ref.feet, ref.fps)
        f = feet_metrics(m.feet, ref.feet, g, m.fps)
    except ValueError:
        return ""
    num = lambda v, d=1: "–" if not np.isfinite(v) else f"{v:.{d}f}"  # noqa: E731
    return (
        f"below ground {num(f['pen_freq'])} % · contact {num(f['contact_height'])} mm · skate {num(f['skate_ratio'])} %"
        + ("" if ref is m else f" · pops {num(f['pops'], 0)}/1000 vs {ref.kind}")
    )


def _inline(text: str, what: str) -> str:
    if "</script" in text.lower() or "<!--" in text:
        raise ValueError(f"{what} holds '</script' or '<!--' and cannot be inlined as is")
    return text


def embed_json(text: str) -> str:
    """JSON text safe inside ``<script type="application/json">``: every ``<``, ``>`` and ``&`` becomes its
    ``\\u`` escape (the same JSON value), so no label or file name can reach a script-state hazard
    (``<!--``, ``<script``, ``</script``) and the page reads it back with ``JSON.parse(textContent)``."""
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def viewer_html(motions: Sequence[Motion], title: str = "htd-refine", joint: str = "left_ankle", **page) -> str:
    """The whole ``view.html`` text (``page``: ``max_frames``, ``frame_range`` of :func:`viewer_data`)."""
    data = json.dumps(viewer_data(motions, title, joint, **page), separators=(",", ":"), allow_nan=False)
    data = embed_json(data)
    parts = {
        "TITLE": html.escape(title),
        "DATA": data,
        "THREE": _inline(_asset("vendor", "three", "three.module.min.js"), "three.module.min.js"),
        "ORBIT": _inline(_asset("vendor", "three", "OrbitControls.js"), "OrbitControls.js"),
        "MAIN": _inline(_asset("viewer", "viewer.js"), "viewer.js"),
    }
    template = _asset("viewer", "viewer.html")
    return re.sub(r"__(TITLE|DATA|THREE|ORBIT|MAIN)__", lambda mt: parts[mt.group(1)], template)


def write_viewer(
    path: Union[str, Path],
    motions: Sequence[Motion],
    title: str = "htd-refine",
    joint: str = "left_ankle",
    body: str = "mesh",
    **page,
) -> Path:
    """Write ``view.html`` atomically; ``body="mesh"`` adds the skinned bodies (:mod:`.skinned`), "capsules" not.

    ``page``: ``max_frames`` / ``frame_range`` of :func:`page_motions` (the capsules and the skinned bodies
    show the same frames)."""
    text = viewer_html(motions, title, joint, **page)
    if body == "mesh":
        shown = page_motions(motions, **page)[0]  # the frames viewer_html kept
        from .skinned import add_skinned_body

        text = add_skinned_body(text, shown)
    with atomic_path(path, suffix=".html") as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
