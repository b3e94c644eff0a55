// htd-refine view: a self-contained three.js viewer of one or more motions (world y up, metres).
// Data come from the JSON block #htd-data written by htd_refine.viz.html (schema documented there).
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const D = JSON.parse(document.getElementById("htd-data").textContent);
const F = D.numFrames;
const J = D.parents.length;

// ---------------------------------------------------------------- renderer, scene, lights
const view = document.getElementById("view");
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
renderer.shadowMap.enabled = true;
renderer.shadowMap.type = THREE.PCFSoftShadowMap;
renderer.domElement.className = "gl";
view.insertBefore(renderer.domElement, view.firstChild);

const scene = new THREE.Scene();
scene.background = new THREE.Color(0x1d2029);
scene.fog = new THREE.Fog(0x1d2029, 14, 40);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
controls.dampingFactor = 0.12;

scene.add(new THREE.HemisphereLight(0xdfe8ff, 0x30281e, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.castShadow = true;
sun.shadow.mapSize.set(2048, 2048);
const sc = sun.shadow.camera;
sc.left = -4; sc.right = 4; sc.top = 4; sc.bottom = -4; sc.near = 0.5; sc.far = 30;
scene.add(sun, sun.target);

const gy = D.groundY;
const ground = new THREE.Mesh(new THREE.PlaneGeometry(200, 200),
  new THREE.MeshStandardMaterial({ color: 0x3a3e48, roughness: 0.95, polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 4 }));
ground.rotation.x = -Math.PI / 2;
ground.position.y = gy;
ground.receiveShadow = true;
scene.add(ground);
// Grid of 1 m pieces (not THREE.GridHelper's long lines: SwiftShader, the software GL of headless
// Chrome, drops lines whose ends lie far outside the view).
{
  const pos = [], N = 20;
  for (let i = -N; i <= N; i++) for (let k = -N; k < N; k++) {
    pos.push(i, 0, k, i, 0, k + 1, k, 0, i, k + 1, 0, i);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  const grid = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0x7a8292 }));
  grid.position.y = gy + 0.003;
  scene.add(grid);
}

// ---------------------------------------------------------------- helpers
const v3 = (arr, i) => new THREE.Vector3(arr[3 * i], arr[3 * i + 1], arr[3 * i + 2]);
const UP = new THREE.Vector3(0, 1, 0);
const sphereGeo = new THREE.SphereGeometry(1, 20, 14);
const cylGeo = new THREE.CylinderGeometry(1, 1, 1, 16, 1, true);
const discGeo = new THREE.CircleGeometry(1, 24);

function placeBone(mesh, a, b, r) {
  const d = new THREE.Vector3().subVectors(b, a);
  const len = d.length();
  mesh.position.copy(a).addScaledVector(d, 0.5);
  mesh.scale.set(r, Math.max(len, 1e-4), r);
  if (len > 1e-6) mesh.quaternion.setFromUnitVectors(UP, d.multiplyScalar(1 / len));
}

function lineFrom(points, colour, opacity = 1) {
  const g = new THREE.BufferGeometry().setFromPoints(points);
  const m = new THREE.LineBasicMaterial({ color: colour, transparent: opacity < 1, opacity });
  return new THREE.Line(g, m);
}

// Per-joint sphere radius: the largest bone radius touching the joint.
const jointR = new Array(J).fill(0.03);
for (const [a, b, r] of D.bones) { jointR[a] = Math.max(jointR[a], r); jointR[b] = Math.max(jointR[b], r); }

// ---------------------------------------------------------------- the motions
const motions = D.motions.map((m, k) => {
  const colour = new THREE.Color(m.colour);
  const mat = new THREE.MeshStandardMaterial({ color: colour, roughness: 0.45, metalness: 0.05 });
  const body = new THREE.Group();
  const bones = D.bones.map(([a, b, r]) => {
    const mesh = new THREE.Mesh(cylGeo, mat);
    mesh.castShadow = true;
    body.add(mesh);
    return { mesh, a, b, r };
  });
  const joints = [];
  for (let j = 0; j < J; j++) {
    const mesh = new THREE.Mesh(sphereGeo, mat);
    mesh.scale.setScalar(j === D.headJoint ? D.headRadius : jointR[j]);
    mesh.castShadow = true;
    body.add(mesh);
    joints.push(mesh);
  }
  scene.add(body);
  // COCO-17 keypoints on the body
  const kpMat = new THREE.MeshBasicMaterial({ color: colour.clone().lerp(new THREE.Color(0xffffff), 0.6) });
  const kps = new THREE.Group();
  const kpMeshes = [];
  for (let i = 0; i < 17; i++) {
    const s = new THREE.Mesh(sphereGeo, kpMat);
    s.scale.setScalar(0.022);
    kps.add(s);
    kpMeshes.push(s);
  }
  scene.add(kps);
  // root trajectory on the ground
  const T = m.joints.length / (3 * J);
  const root = [];
  for (let t = 0; t < T; t++) { const p = v3(m.joints, t * J); p.y = gy + 0.004; root.push(p); }
  const traj = lineFrom(root, colour, 0.9);
  scene.add(traj);
  // contacts: discs under locked points (current frame) and faint footprints of past locks
  const contactMat = new THREE.MeshBasicMaterial({ color: 0xffe628, side: THREE.DoubleSide });
  const contacts = new THREE.Group();
  const cMeshes = [];
  for (let i = 0; i < 8; i++) {
    const c = new THREE.Mesh(discGeo, contactMat);
    c.rotation.x = -Math.PI / 2;
    c.scale.setScalar(0.045);
    contacts.add(c);
    cMeshes.push(c);
  }
  scene.add(contacts);
  return { data: m, T, body, bones, joints, kps, kpMeshes, traj, contacts, cMeshes, colour, visible: true };
});

// ---------------------------------------------------------------- the video camera
const cam = D.camera;
const camGroup = new THREE.Group();
if (cam) {
  const path = [];
  for (let t = 0; t < cam.centres.length / 3; t++) path.push(v3(cam.centres, t));
  camGroup.add(lineFrom(path, 0xbfc4cc, 0.7));
  const fg = new THREE.BufferGeometry();
  fg.setAttribute("position", new THREE.BufferAttribute(new Float32Array(16 * 3), 3));
  camGroup.userData.frustum = new THREE.LineSegments(fg, new THREE.LineBasicMaterial({ color: 0xeeeeee }));
  camGroup.add(camGroup.userData.frustum);
  scene.add(camGroup);
}

function updateFrustum(t) {
  const P = cam.frustum, o = 15 * t;
  const p = i => [P[o + 3 * i], P[o + 3 * i + 1], P[o + 3 * i + 2]];
  const segs = [[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [2, 3], [3, 4], [4, 1]];
  const arr = camGroup.userData.frustum.geometry.attributes.position;
  segs.forEach(([a, b], i) => { arr.setXYZ(2 * i, ...p(a)); arr.setXYZ(2 * i + 1, ...p(b)); });
  arr.needsUpdate = true;
  camGroup.userData.frustum.geometry.computeBoundingSphere();
}

// ---------------------------------------------------------------- UI
const $ = id => document.getElementById(id);
const slider = $("slider"), playBtn = $("play"), label = $("frameLabel"), speedSel = $("speed"), jointSel = $("joint");
slider.max = String(F - 1);
D.jointNames.forEach((n, j) => { const o = document.createElement("option"); o.value = j; o.textContent = n; jointSel.appendChild(o); });
jointSel.value = String(D.defaultJoint);

const state = { frame: 0, playing: false, keypoints: true, contacts: true, trajectories: true, camera: !!cam,
                follow: true, inset: !!D.hasImage, acc: 0, last: performance.now() };

function toggle(text, colour, init, onChange) {
  const l = document.createElement("label");
  l.className = "tog";
  const c = document.createElement("input");
  c.type = "checkbox"; c.checked = init;
  c.dataset.name = text;
  c.addEventListener("change", () => { onChange(c.checked); setFrame(state.frame); });
  l.appendChild(c);
  if (colour) { const s = document.createElement("span"); s.className = "sw"; s.style.background = colour; l.appendChild(s); }
  l.appendChild(document.createTextNode(text));
  $("toggles").appendChild(l);
}
const labelCount = {};
motions.forEach(m => { labelCount[m.data.label] = (labelCount[m.data.label] || 0) + 1; });
motions.forEach(m => {  // several people share a label: name each toggle by person
  const name = labelCount[m.data.label] > 1 ? `${m.data.label} · person ${m.data.person}` : m.data.label;
  toggle(name, m.data.colour, true, on => { m.visible = on; drawPlot(); });
});
toggle("keypoints", "#aaff3c", true, on => { state.keypoints = on; });
toggle("contacts", "#ffe628", true, on => { state.contacts = on; });
toggle("trajectories", null, true, on => { state.trajectories = on; });
if (cam) toggle("video camera", "#eeeeee", true, on => { state.camera = on; });
if (D.hasImage) toggle("camera view", null, true, on => { state.inset = on; });
toggle("follow", null, true, on => { state.follow = on; });

// ---------------------------------------------------------------- per-frame update
let lastTarget = null;
function leadRoot(f) {  // the last motion present (the refinement), visible or not: hiding one must not move the view
  for (let k = motions.length - 1; k >= 0; k--) {
    const t = motions[k].data.lookup[f];
    if (t >= 0) return v3(motions[k].data.joints, t * J);
  }
  return new THREE.Vector3(0, gy + 0.9, 0);
}

const frameHooks = [];
function setFrame(f) {
  state.frame = Math.max(0, Math.min(F - 1, Math.round(f)));
  slider.value = String(state.frame);
  const sec = state.frame / D.fps;
  const S = D.frameStride || 1;  // > 1: a long motion decimated to every S-th video frame
  label.textContent = `frame ${state.frame * S + D.startFrame} / ${(F - 1) * S + D.startFrame} · ${sec.toFixed(2)} s`;
  for (const m of motions) {
    const t = m.data.lookup[state.frame];
    const on = m.visible && t >= 0;
    m.body.visible = on;
    m.kps.visible = on && state.keypoints;
    m.traj.visible = m.visible && state.trajectories;
    m.contacts.visible = on && state.contacts;
    if (!on) continue;
    const P = m.data.joints, o = t * J;
    for (const b of m.bones) placeBone(b.mesh, v3(P, o + b.a), v3(P, o + b.b), b.r);
    for (let j = 0; j < J; j++) m.joints[j].position.copy(v3(P, o + j));
    const head = v3(P, o + D.headJoint), neck = v3(P, o + D.neckJoint);
    m.joints[D.headJoint].position.copy(head).addScaledVector(head.clone().sub(neck).normalize(), 0.55 * D.headRadius);
    for (let i = 0; i < 17; i++) m.kpMeshes[i].position.copy(v3(m.data.coco, t * 17 + i));
    for (let i = 0; i < 8; i++) {
      const locked = m.data.contact[t * 8 + i] > 0;
      m.cMeshes[i].visible = locked;
      if (locked) { const p = v3(m.data.contactPts, t * 8 + i); p.y = gy + 0.006; m.cMeshes[i].position.copy(p); }
    }
  }
  if (cam) {
    const t = cam.lookup[state.frame];
    camGroup.visible = state.camera;
    if (t >= 0) updateFrustum(t);
  }
  // follow: move the orbit target (and the eye with it) with the person
  const r = leadRoot(state.frame);
  const target = new THREE.Vector3(r.x, gy + 0.85, r.z);
  if (state.follow && lastTarget) {
    const d = target.clone().sub(lastTarget);
    camera.position.add(d);
    controls.target.add(d);
  }
  lastTarget = target;
  sun.position.set(target.x + 3, gy + 8, target.z + 4);
  sun.target.position.copy(target);
  for (const hook of frameHooks) hook(state.frame);  // e.g. the skinned body (skinned.js)
  drawInset();
  drawPlot();
  render();
}

// ---------------------------------------------------------------- inset: video camera view
const inset = $("inset");
function drawInset() {
  inset.style.display = state.inset ? "block" : "none";
  if (!state.inset) return;
  const [w, h] = D.imageSize;
  const S = 240 / Math.max(w, h);
  inset.width = Math.round(w * S); inset.height = Math.round(h * S);
  const g = inset.getContext("2d");
  g.fillStyle = "#0d0f13"; g.fillRect(0, 0, inset.width, inset.height);
  g.lineCap = "round";
  for (const m of motions) {
    const t = m.data.lookup[state.frame];
    if (!m.visible || t < 0 || !m.data.uv) continue;
    const uv = m.data.uv, o = t * J * 2;
    g.strokeStyle = m.data.colour; g.lineWidth = 2;
    g.beginPath();
    for (let j = 1; j < J; j++) {
      const p = D.parents[j];
      g.moveTo(uv[o + 2 * p] * S, uv[o + 2 * p + 1] * S);
      g.lineTo(uv[o + 2 * j] * S, uv[o + 2 * j + 1] * S);
    }
    g.stroke();
  }
  if (state.keypoints && D.kp2d) {
    const t = D.kp2d.lookup[state.frame];
    if (t >= 0) {
      g.fillStyle = "#aaff3c";
      for (let i = 0; i < 17; i++) {
        if (D.kp2d.conf[t * 17 + i] < 0.3) continue;
        g.fillRect(D.kp2d.points[t * 34 + 2 * i] * S - 1.5, D.kp2d.points[t * 34 + 2 * i + 1] * S - 1.5, 3, 3);
      }
    }
  }
  g.fillStyle = "#8b919d"; g.font = "11px system-ui, sans-serif"; g.fillText("video camera view", 6, 14);
}

// ---------------------------------------------------------------- the speed / acceleration plot
const plot = $("plot");
const series = new Map();  // joint → per motion {v, a} on the timeline (NaN where undefined)
function dynamics(j) {
  if (series.has(j)) return series.get(j);
  const out = motions.map(m => {
    const v = new Float64Array(F).fill(NaN), a = new Float64Array(F).fill(NaN);
    const P = m.data.joints, lk = m.data.lookup, fps = D.fps;
    const at = t => v3(P, t * J + j);
    for (let f = 0; f < F; f++) {
      const t = lk[f];
      if (t < 1) continue;
      v[f] = at(t).distanceTo(at(t - 1)) * fps;  // conventions: velocity from frame 1
      if (t + 1 < m.T) a[f] = at(t + 1).sub(at(t).multiplyScalar(2)).add(at(t - 1)).length() * fps * fps;
    }
    return { v, a };
  });
  series.set(j, out);
  return out;
}
function robustMax(arrs) {
  const vals = [];
  for (const x of arrs) for (const y of x) if (Number.isFinite(y)) vals.push(y);
  if (!vals.length) return 1;
  vals.sort((p, q) => p - q);
  return Math.max(vals[Math.floor(0.995 * (vals.length - 1))] * 1.1, 1e-3);
}
function drawPlot() {
  const dpr = window.devicePixelRatio || 1;
  const W = plot.clientWidth, H = plot.clientHeight;
  if (plot.width !== Math.round(W * dpr)) { plot.width = Math.round(W * dpr); plot.height = Math.round(H * dpr); }
  const g = plot.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, W, H);
  const j = Number(jointSel.value);
  const dyn = dynamics(j);
  const L = 46, R = 10, half = H / 2;
  const x = f => L + (W - L - R) * f / Math.max(F - 1, 1);
  ["v", "a"].forEach((key, row) => {
    const y0 = row * half + 6, y1 = (row + 1) * half - 6;
    const vis = dyn.filter((_, k) => motions[k].visible).map(s => s[key]);
    const top = robustMax(vis);
    g.strokeStyle = "#2c313c"; g.lineWidth = 1;
    g.beginPath(); g.moveTo(L, y1); g.lineTo(W - R, y1); g.moveTo(L, (y0 + y1) / 2); g.lineTo(W - R, (y0 + y1) / 2); g.stroke();
    g.fillStyle = "#8b919d"; g.font = "10px system-ui, sans-serif"; g.textAlign = "right";
    g.fillText(top.toPrecision(2), L - 4, y0 + 8);
    g.fillText(key === "v" ? "m/s" : "m/s²", L - 4, (y0 + y1) / 2 + 4);
    g.fillText("0", L - 4, y1);
    dyn.forEach((s, k) => {
      if (!motions[k].visible) return;
      g.strokeStyle = motions[k].data.colour; g.lineWidth = motions[k].data.kind === "refined" ? 1.6 : 1;
      g.beginPath();
      let pen = false;
      for (let f = 0; f < F; f++) {
        const val = s[key][f];
        if (!Number.isFinite(val)) { pen = false; continue; }
        const yy = y1 - (y1 - y0) * Math.min(val / top, 1.02);
        if (pen) g.lineTo(x(f), yy); else { g.moveTo(x(f), yy); pen = true; }
      }
      g.stroke();
    });
  });
  g.textAlign = "right"; g.font = "10px system-ui, sans-serif";  // feet metrics per motion (issue 21)
  motions.filter(m => m.visible && m.data.feet).forEach((m, k) => {
    g.fillStyle = m.data.colour; g.fillText(m.data.label + ": " + m.data.feet, W - R - 2, 12 + 12 * k);
  });
  g.strokeStyle = "#f0f0f0"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(x(state.frame), 0); g.lineTo(x(state.frame), H); g.stroke();
}
plot.addEventListener("click", e => {
  const r = plot.getBoundingClientRect();
  setFrame((e.clientX - r.left - 46) / (r.width - 56) * (F - 1));
});
jointSel.addEventListener("change", drawPlot);

// ---------------------------------------------------------------- playback and events
slider.addEventListener("input", () => setFrame(Number(slider.value)));
playBtn.addEventListener("click", () => setPlaying(!state.playing));
function setPlaying(p) {
  state.playing = p;
  playBtn.textContent = p ? "Pause" : "Play";
  state.last = performance.now();
  state.acc = 0;
}
window.addEventListener("keydown", e => {
  if (e.target.tagName === "SELECT") return;
  if (e.code === "Space") { setPlaying(!state.playing); e.preventDefault(); }
  if (e.code === "ArrowRight") { setPlaying(false); setFrame(state.frame + 1); e.preventDefault(); }
  if (e.code === "ArrowLeft") { setPlaying(false); setFrame(state.frame - 1); e.preventDefault(); }
});

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  drawPlot();
  render();
}
window.addEventListener("resize", resize);

function render() { renderer.render(scene, camera); }

function loop(now) {
  requestAnimationFrame(loop);
  if (state.playing) {
    state.acc += (now - state.last) / 1000 * D.fps * Number(speedSel.value);
    if (state.acc >= 1) {
      const n = Math.floor(state.acc);
      state.acc -= n;
      setFrame((state.frame + n) % F);
    }
  }
  state.last = now;
  if (controls.update()) render();
}

// start: look at the person from the side the video camera saw them, a little higher and further back
const r0 = leadRoot(0);
const tgt0 = new THREE.Vector3(r0.x, gy + 0.85, r0.z);
let dir = new THREE.Vector3(0.6, 0, 1);
if (cam) {
  const c0 = v3(cam.centres, Math.max(cam.lookup[0], 0));
  dir = new THREE.Vector3(c0.x - tgt0.x, 0, c0.z - tgt0.z);
  if (dir.length() < 1e-3) dir.set(0, 0, 1);
  dir.normalize().applyAxisAngle(UP, -0.6);
}
dir.normalize();
camera.position.copy(tgt0).addScaledVector(dir, 3.8).add(new THREE.Vector3(0, 1.2, 0));
controls.target.copy(tgt0);
controls.update();
resize();
setFrame(0);
requestAnimationFrame(loop);

// A small API for scripts and tests: viewer.setFrame(f), viewer.frame(), viewer.numFrames.
window.viewer = { setFrame, frame: () => state.frame, numFrames: F, setPlaying, scene, camera, render, ready: true,
                  motions, toggle, frameHooks, startFrame: D.startFrame, fps: D.fps };
document.body.dataset.ready = "1";
