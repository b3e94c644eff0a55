"""The skinned body in ``view.html``: the GLB of :mod:`htd_refine.io.writers.gltf`, inlined and drawn by three.js.

:func:`add_skinned_body` takes the viewer's HTML and adds, before ``</body>``: the GLB of every motion
that carries its parameters (one person node per motion, base64), three.js 0.170.0's ``GLTFLoader``
and ``BufferGeometryUtils`` (vendored from npm, MIT, unmodified) and ``viewer/skinned.js``. The
loaders are served from ``blob:`` URLs like the rest of the viewer, so the page still opens offline.
The page gets a "skinned body" toggle that switches back to capsules.
"""
from __future__ import annotations

import base64
import json
from importlib import resources
from typing import Sequence

import numpy as np


def _asset(*parts: str) -> str:
    return resources.files("htd_refine.viz").joinpath(*parts).read_text(encoding="utf-8")


def viewer_glb(motions: Sequence) -> tuple[bytes, list]:
    """(GLB bytes, per-motion person node name or None) for the motions that carry a sequence."""
    from ..io.writers.gltf import glb_bytes, glb_document

    seqs, names = [], []
    for k, m in enumerate(motions):
        seq = getattr(m, "sequence", None)
        if seq is None or seq.num_frames != m.num_frames:
            names.append(None)
            continue
        seqs.append(seq.replace(meta={**seq.meta, "frames": np.asarray(m.frames), "track": f"_m{k}"}))
        names.append(f"person_m{k}")
    if not seqs:
        return b"", names
    doc, binary = glb_document(seqs, camera=False)
    return glb_bytes(doc, binary), names


def _block(kind: str, ident: str, text: str) -> str:
    if "</script" in text.lower() or "<!--" in text:
        raise ValueError(f"{ident} holds '</script' or '<!--' and cannot be inlined as is")
    return f'<script type="{kind}" id="{ident}">{text}</script>\n'


BOOT = """<script>
(function () {  // GLTFLoader imports BufferGeometryUtils by a relative path: point it at its blob: URL
  function url(text) { return URL.createObjectURL(new Blob([text], { type: "text/javascript" })); }
  var t = function (id) { return document.getElementById(id).textContent; };
  var utils = url(t("three-bgu-src"));
  var loader = url(t("three-gltf-src").split("'../utils/BufferGeometryUtils.js'").join(JSON.stringify(utils)));
  var s = document.createElement("script");
  s.type = "module";
  s.textContent = t("skinned-src").split("__GLTF_LOADER_URL__").join(loader);
  document.body.appendChild(s);
})();
</script>
"""


def add_skinned_body(html_text: str, motions: Sequence) -> str:
    """The viewer HTML with the skinned bodies added (unchanged when no motion carries its parameters)."""
    glb, names = viewer_glb(motions)
    if not glb or "</body>" not in html_text:
        return html_text
    extra = (_block("text/plain", "htd-glb", base64.b64encode(glb).decode("ascii"))
             + _block("application/json", "htd-glb-map", json.dumps(names))
             + _block("text/plain", "three-bgu-src", _asset("vendor", "three", "BufferGeometryUtils.js"))
             + _block("text/plain", "three-gltf-src", _asset("vendor", "three", "GLTFLoader.js"))
             + _block("text/plain", "skinned-src", _asset("viewer", "skinned.js")) + BOOT)
    i = html_text.rindex("</body>")
    return html_text[:i] + extra + html_text[i:]
