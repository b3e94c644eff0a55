"""The skinned body in headless Chromium: three.js's GLTFLoader loads the exported GLB and the viewer's
embedded one, and the canvas changes as the animation plays. Skips like tests/viz/test_html_browser.py."""
import base64
import io
import time

import numpy as np
import pytest

from htd_refine.cli import main
from htd_refine.io.npz import save_sequence_npz
from htd_refine.viz.skinned import BOOT, _asset, _block
from tests.helpers.scenes import _seq


def _wait(d, script, want, tries=200):
    for _ in range(tries):
        v = d.execute_script(script)
        if v == want:
            return v
        time.sleep(0.1)
    return d.execute_script(script)


def _png(d, css):
    from PIL import Image

    r = d.find_element("css selector", css).rect  # a page screenshot, cropped: always a freshly composited frame
    img = np.asarray(Image.open(io.BytesIO(d.get_screenshot_as_png())).convert("RGB")).astype(int)
    return img[int(r["y"]):int(r["y"] + r["height"]), int(r["x"]):int(r["x"] + r["width"])]


PAGE = """<!DOCTYPE html><html><head><meta charset="utf-8"><link rel="icon" href="data:,"></head>
<body style="margin:0"><canvas id="c" width="480" height="480"></canvas>
<script type="text/plain" id="three-src">{three}</script>
<script>
(function () {{
  var map = document.createElement("script"); map.type = "importmap";
  var src = document.getElementById("three-src").textContent;
  var url = URL.createObjectURL(new Blob([src], {{ type: "text/javascript" }}));
  map.textContent = JSON.stringify({{ imports: {{ three: url }} }});
  document.head.appendChild(map);
}})();
</script>
{blocks}
</body></html>"""

MAIN = """
import * as THREE from "three";
import { GLTFLoader } from "__GLTF_LOADER_URL__";
const bytes = Uint8Array.from(atob(document.getElementById("htd-glb").textContent.trim()), c => c.charCodeAt(0));
const gltf = await new GLTFLoader().parseAsync(bytes.buffer, "");
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x202020);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.5));
scene.add(gltf.scene);
gltf.scene.traverse(o => { if (o.isMesh) o.frustumCulled = false; });
scene.updateMatrixWorld(true);
const renderer = new THREE.WebGLRenderer({ canvas: document.getElementById("c"), antialias: true });
const camera = gltf.cameras[0];  // the video camera, animated with the motion: the body is in its view
const mixer = new THREE.AnimationMixer(gltf.scene);
for (const c of gltf.animations) {
  const a = mixer.clipAction(c); a.setLoop(THREE.LoopOnce); a.clampWhenFinished = true; a.play();
}
let skinned = 0, bones = 0;
gltf.scene.traverse(o => { if (o.isSkinnedMesh) skinned++; if (o.isBone) bones++; });
window.show = t => {
  mixer.setTime(t); scene.updateMatrixWorld(true); renderer.render(scene, camera);
  return renderer.info.render.triangles;
};
(function loop() { renderer.render(scene, camera); requestAnimationFrame(loop); })();  // screenshots see a fresh frame
window.show(0);
document.body.dataset.info = JSON.stringify({ skinned, bones, clips: gltf.animations.length,
  duration: gltf.animations[0].duration, cameras: gltf.cameras.length });
"""


def test_gltfloader_loads_the_exported_glb(driver, tmp_path):
    d = driver
    seq = _seq(T=40, walk=1.0)
    p = tmp_path / "refined.npz"
    save_sequence_npz(p, seq)
    glb = tmp_path / "m.glb"
    assert main(["export", str(p), "--to", "glb", "-o", str(glb)]) == 0
    blocks = (_block("text/plain", "htd-glb", base64.b64encode(glb.read_bytes()).decode())
              + _block("text/plain", "three-bgu-src", _asset("vendor", "three", "BufferGeometryUtils.js"))
              + _block("text/plain", "three-gltf-src", _asset("vendor", "three", "GLTFLoader.js"))
              + _block("text/plain", "skinned-src", MAIN) + BOOT)
    page = tmp_path / "page.html"
    page.write_text(
        PAGE.format(three=_asset("vendor", "three", "three.module.min.js"), blocks=blocks), encoding="utf-8"
    )
    d.get(page.as_uri())
    info = None
    for _ in range(200):
        info = d.execute_script("return document.body.dataset.info")
        if info:
            break
        time.sleep(0.1)
    logs = [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]
    assert info, f"GLTFLoader did not load the GLB: {logs}"
    import json

    info = json.loads(info)
    assert info["skinned"] == 1 and info["bones"] == 24 and info["clips"] == 1 and info["cameras"] == 1
    assert info["duration"] == pytest.approx((seq.num_frames - 1) / seq.fps, abs=1e-4)
    tri = d.execute_script("return window.show(0)")
    assert tri > 1000, f"{tri} triangles drawn"
    time.sleep(0.3)
    a = _png(d, "#c")
    d.execute_script(f"window.show({(seq.num_frames - 1) / seq.fps})")
    time.sleep(0.3)
    b = _png(d, "#c")
    assert (np.abs(a - 32).sum(-1) > 30).mean() > 0.01, "the body is not drawn"
    assert np.abs(a - b).sum(-1).astype(bool).mean() > 0.002, "the canvas does not change as the animation plays"
    assert not logs, logs


def test_viewer_draws_skinned_bodies(driver, tmp_path):
    d = driver
    save_sequence_npz(tmp_path / "refined.npz", _seq(T=40, walk=1.0, kp=True))
    save_sequence_npz(tmp_path / "init.npz", _seq(T=40, walk=1.0, dx=0.5))
    out = tmp_path / "view.html"
    assert main(["view", str(tmp_path / "refined.npz"), "--init", str(tmp_path / "init.npz"), "-o", str(out)]) == 0
    d.get(out.as_uri())
    assert _wait(d, "return document.body.dataset.skinned", "2") == "2", d.get_log("browser")
    errors = [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, errors
    d.execute_script("viewer.setFrame(0)")
    time.sleep(0.6)
    mesh0 = _png(d, "canvas.gl")
    d.execute_script("viewer.setFrame(30)")
    time.sleep(0.6)
    mesh30 = _png(d, "canvas.gl")
    assert np.abs(mesh0 - mesh30).sum(-1).astype(bool).mean() > 0.002, "skinned bodies do not move"
    # the toggle brings the capsules back: same frame, different picture
    d.execute_script("document.querySelector('input[data-name=\"skinned body\"]').click()")
    time.sleep(0.6)
    caps30 = _png(d, "canvas.gl")
    assert np.abs(caps30 - mesh30).sum(-1).astype(bool).mean() > 0.002
    # --body capsules writes no GLB
    out2 = tmp_path / "caps.html"
    assert main(["view", str(tmp_path / "refined.npz"), "--body", "capsules", "-o", str(out2)]) == 0
    assert 'id="htd-glb"' not in out2.read_text(encoding="utf-8") and 'id="htd-glb"' in out.read_text(encoding="utf-8")
