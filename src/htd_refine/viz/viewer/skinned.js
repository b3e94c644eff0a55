// Skinned bodies in view.html: the GLB that `htd-refine export --to glb` writes (one person node per
// motion, same order as D.motions), loaded with three.js's GLTFLoader and posed by its AnimationMixer at
// each viewer frame. A "skinned body" toggle switches back to the capsules. Loaded after viewer.js.
import * as THREE from "three";
import { GLTFLoader } from "__GLTF_LOADER_URL__";

function waitViewer() {
  return new Promise(resolve => {
    const poll = () => (window.viewer && window.viewer.ready ? resolve(window.viewer) : setTimeout(poll, 20));
    poll();
  });
}

const b64 = document.getElementById("htd-glb").textContent.trim();
const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
const V = await waitViewer();
const gltf = await new GLTFLoader().parseAsync(bytes.buffer, "");
const mapping = JSON.parse(document.getElementById("htd-glb-map").textContent);  // motion index -> person node name
const root = gltf.scene;
V.scene.add(root);
const mixer = new THREE.AnimationMixer(root);
for (const clip of gltf.animations) {  // LoopOnce + clamp: the last frame is the last pose, not the first again
  const a = mixer.clipAction(clip);
  a.setLoop(THREE.LoopOnce);
  a.clampWhenFinished = true;
  a.play();
}
const skinned = [];  // [{motion, group, meshes}]
mapping.forEach((name, k) => {
  if (name === null) return;
  const m = V.motions[k];
  const mesh = root.getObjectByName(name + "_body");
  if (!m || !mesh) return;
  const meshes = [];
  mesh.traverse(o => {
    if (o.isSkinnedMesh || o.isMesh) {
      o.material = new THREE.MeshStandardMaterial({ color: new THREE.Color(m.data.colour), roughness: 0.65,
                                                     metalness: 0.0, transparent: m.data.kind === "init", opacity: m.data.kind === "init" ? 0.7 : 1.0 });
      o.castShadow = true;
      o.frustumCulled = false;  // the bind-pose bounds do not follow the animation
      meshes.push(o);
    }
  });
  skinned.push({ motion: m, k, meshes });
});
let useMesh = skinned.length > 0;
function apply(f) {
  mixer.setTime((f + V.startFrame) / V.fps);
  for (const s of skinned) {
    const t = s.motion.data.lookup[f];
    const on = useMesh && s.motion.visible && t >= 0;
    for (const o of s.meshes) o.visible = on;
    if (on) s.motion.body.visible = false;  // the capsules give way to the surface
  }
}
V.frameHooks.push(apply);
if (skinned.length) V.toggle("skinned body", null, true, on => { useMesh = on; });
V.setFrame(V.frame());
document.body.dataset.skinned = String(skinned.length);
