"""export --to glb|fbx|blend: file content, Khronos's validator, and another program importing each file.

External tools, each test skipping with a message where its tool is missing (.ci/run installs them):
- node + npm's gltf-validator in $GLTF_VALIDATOR_DIR (default ~/.cache/htd-refine/node);
- Debian's Blender 3.4 (`apt-get install blender python3-numpy`) as the independent importer;
- a bpy 5.0 Python ($HTD_REFINE_BPY_PYTHON, e.g. a venv with `pip install "bpy==5.0.*"`) as the writer of
  FBX / .blend; without it, Debian's Blender writes them (then the FBX is read back by the same Blender).
"""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.cli import main
from htd_refine.conventions import SMPL_JOINT_NAMES
from htd_refine.io.npz import save_sequence_npz
from htd_refine.io.people import save_people_npz
from htd_refine.io.writers.blender import _env
from htd_refine.io.writers.gltf import accessor, read_glb
from htd_refine.io.writers.rig import bone_names
from htd_refine.sequence import MotionSequence

BLENDER = shutil.which("blender")
NODE = shutil.which("node")
VALIDATOR_DIR = Path(os.environ.get("GLTF_VALIDATOR_DIR", Path.home() / ".cache" / "htd-refine" / "node"))
BPY_PYTHON = os.environ.get("HTD_REFINE_BPY_PYTHON")
FPS = 30.0


def _seq(T=48, dx=0.0, track=0, start=0):
    rng = np.random.default_rng(track)
    t = np.arange(T) / FPS
    pose = np.zeros((T, 23, 3))
    pose[:, 0, 0] = 0.5 * np.sin(2 * np.pi * t)  # hips swing
    pose[:, 1, 0] = -0.5 * np.sin(2 * np.pi * t)
    pose[:, 3, 0] = 0.6 + 0.5 * np.sin(2 * np.pi * t)  # knees
    pose[:, 15, 2] = -1.1  # arms down
    pose[:, 16, 2] = 1.1
    pose[:, 17, 1] = -0.6 * (1 + np.sin(3 * t))  # elbow
    pose += 0.05 * rng.standard_normal(pose.shape)
    go = np.zeros((T, 3))
    go[:, 1] = 0.3 * t
    transl = np.stack((dx + 0.8 * t, 0.02 * np.sin(4 * t), 0.3 * t), 1)
    # a hand-held camera 4 m away looking at the person
    C = np.stack((dx + 0.5 * t + 0.05 * np.sin(5 * t), 1.4 + 0.02 * np.cos(7 * t), 4.0 + 0.1 * t), 1)
    R = np.zeros((T, 3, 3))
    for i in range(T):
        z = np.array([dx + 0.8 * t[i], 0.9, 0.3 * t[i]]) - C[i]
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, -1.0, 0.0])
        x /= np.linalg.norm(x)
        R[i] = np.stack((x, np.cross(z, x), z))
    tw = -np.einsum("tij,tj->ti", R, C)
    K = np.array([[900.0, 0, 350.0], [0, 905.0, 650.0], [0, 0, 1]])  # principal point off-centre
    return MotionSequence(global_orient=go, body_pose=pose.reshape(T, 69), transl=transl, R_w2c=R, t_w2c=tw, K=K,
                          fps=FPS, family="smpl", image_size=(720, 1280),
                          meta={"frames": np.arange(start, start + T), "track": track})


def _npz(tmp_path):
    p = tmp_path / "refined.npz"
    seq = _seq()
    out = pose_sequence(SkeletonBody("smpl"), seq)
    save_sequence_npz(p, seq, joints_world=out.joints.numpy())
    return p, seq, out.joints.numpy().astype(np.float64)


# ---------------------------------------------------------------- content, without external tools
def _fk(doc, binary, person_root, t_index):
    """World joint positions from the GLB's nodes and animation at key ``t_index`` (glTF semantics, numpy)."""
    from scipy.spatial.transform import Rotation

    nodes = doc["nodes"]
    anim = {}
    for ch in doc["animations"][0]["channels"]:
        s = doc["animations"][0]["samplers"][ch["sampler"]]
        anim[(ch["target"]["node"], ch["target"]["path"])] = accessor(doc, binary, s["output"])[t_index]
    world = {}

    def visit(n, M):
        node = nodes[n]
        T = np.eye(4)
        T[:3, 3] = anim.get((n, "translation"), node.get("translation", [0, 0, 0]))
        q = anim.get((n, "rotation"), node.get("rotation", [0, 0, 0, 1]))
        T[:3, :3] = Rotation.from_quat(q).as_matrix()
        W = M @ T
        world[n] = W
        for c in node.get("children", []):
            visit(c, W)

    visit(person_root, np.eye(4))
    return world


def test_glb_content_matches_joints_world(tmp_path):
    p, seq, J = _npz(tmp_path)
    out = tmp_path / "m.glb"
    assert main(["export", str(p), "--to", "glb", "-o", str(out)]) == 0
    doc, binary = read_glb(out)
    assert doc["asset"]["version"] == "2.0"
    names = [n["name"] for n in doc["nodes"]]
    root = names.index("person0")
    joints = [names.index(n) for n in SMPL_JOINT_NAMES]
    times = accessor(doc, binary, doc["animations"][0]["samplers"][0]["input"])
    assert len(times) == seq.num_frames and np.allclose(np.diff(times), 1 / FPS, atol=1e-6)
    for k in (0, 17, seq.num_frames - 1):
        W = _fk(doc, binary, root, k)
        got = np.array([W[j][:3, 3] for j in joints])
        assert np.abs(got - J[k]).max() < 1e-4
    # the skinned mesh: 4 normalised weights on the skin's joints, bind matrices = inverse rest transforms
    prim = doc["meshes"][0]["primitives"][0]
    w = accessor(doc, binary, prim["attributes"]["WEIGHTS_0"])
    assert np.allclose(w.sum(1), 1.0, atol=1e-6)
    assert len(accessor(doc, binary, prim["attributes"]["POSITION"])) == _n_vertices()
    # the camera: node at the camera centre, its −z axis along the optical axis, yfov from fy and the height
    cam = doc["nodes"][names.index("video_camera")]
    assert doc["cameras"][0]["perspective"]["aspectRatio"] == pytest.approx(720 / 1280)
    assert doc["cameras"][0]["perspective"]["yfov"] == pytest.approx(2 * np.arctan(640 / 905.0))
    ci = names.index("video_camera")
    ch = {c["target"]["path"]: doc["animations"][0]["samplers"][c["sampler"]]["output"]
          for c in doc["animations"][0]["channels"] if c["target"]["node"] == ci}
    from scipy.spatial.transform import Rotation

    for k in (0, 30):
        C = accessor(doc, binary, ch["translation"])[k]
        R = Rotation.from_quat(accessor(doc, binary, ch["rotation"])[k]).as_matrix()
        assert np.allclose(C, -seq.R_w2c[k].T @ seq.t_w2c[k], atol=1e-5)
        assert np.allclose(R @ [0, 0, -1], seq.R_w2c[k][2], atol=1e-5)  # looking along the camera's z
        assert np.allclose(R @ [0, 1, 0], -seq.R_w2c[k][1], atol=1e-5)  # glTF up = −(OpenCV y)
    assert cam["extras"]["image_size"] == [720, 1280]


def test_glb_every_person_and_mixamo_names(tmp_path):
    a, b = _seq(track=0), _seq(T=30, dx=1.0, track=3, start=10)
    p = tmp_path / "people.npz"
    save_people_npz(p, [a, b], np.arange(a.num_frames), a.R_w2c, a.t_w2c, a.K)
    out = tmp_path / "people.glb"
    assert main(["export", str(p), "--to", "glb", "--rig", "mixamo", "-o", str(out)]) == 0
    doc, binary = read_glb(out)
    names = [n["name"] for n in doc["nodes"]]
    assert "person0" in names and "person3" in names and len(doc["skins"]) == 2
    assert names.count("mixamorig:Hips") == 2 and "mixamorig:LeftForeArm" in names
    assert bone_names("mixamo")[0] == "mixamorig:Hips"
    # the late track keeps its place in time: its first key at frame 10
    ins = [doc["animations"][0]["samplers"][c["sampler"]]["input"] for c in doc["animations"][0]["channels"]]
    starts = sorted({round(float(accessor(doc, binary, i)[0]) * FPS) for i in ins})
    assert starts == [0, 10]


def test_export_refusals(tmp_path, capsys, monkeypatch):
    p, _, _ = _npz(tmp_path)
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    for to in ("glb", "fbx", "blend"):  # refused before any reading or Blender start
        assert main(["export", str(p), "--to", to, "-o", str(blocked / f"x.{to}")]) == 2
        assert f"x.{to}" in capsys.readouterr().err


def test_fbx_without_blender_names_the_extra(tmp_path, capsys, monkeypatch):
    p, _, _ = _npz(tmp_path)
    monkeypatch.setenv("HTD_REFINE_NO_BPY", "1")
    monkeypatch.setenv("PATH", str(tmp_path))  # no blender on PATH
    for to in ("fbx", "blend"):
        assert main(["export", str(p), "--to", to, "-o", str(tmp_path / f"x.{to}")]) == 2
        err = capsys.readouterr().err
        assert ".[blender]" in err and "--blender" in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / f"x.{to}").exists()
    assert main(["export", str(p), "--to", "glb", "--video", str(p), "-o", str(tmp_path / "x.glb")]) == 2
    assert "--video" in capsys.readouterr().err


# ---------------------------------------------------------------- Khronos glTF validator
def test_gltf_validator_reports_no_errors(tmp_path):
    mod = VALIDATOR_DIR / "node_modules" / "gltf-validator"
    if NODE is None or not mod.is_dir():
        pytest.skip(f"needs node and npm's gltf-validator in {VALIDATOR_DIR} (npm install --prefix DIR gltf-validator)")
    a, b = _seq(track=0), _seq(T=30, dx=1.0, track=1, start=5)
    p = tmp_path / "people.npz"
    save_people_npz(p, [a, b], np.arange(a.num_frames), a.R_w2c, a.t_w2c, a.K)
    out = tmp_path / "people.glb"
    assert main(["export", str(p), "-o", str(out)]) == 0  # format from the suffix
    js = ("const v=require(process.argv[1]);const d=new Uint8Array(require('fs').readFileSync(process.argv[2]));"
          "v.validateBytes(d).then(r=>console.log(JSON.stringify(r.issues))).catch(e=>{console.error(e);process.exit(1)})")
    r = subprocess.run([NODE, "-e", js, str(mod), str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    issues = json.loads(r.stdout)
    assert issues["numErrors"] == 0, issues["messages"][:5]
    assert issues["numWarnings"] == 0, issues["messages"][:5]


# ---------------------------------------------------------------- Blender imports the files
BONES_SCRIPT = r"""
import bpy, sys, json
import numpy
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Debian's Blender 3.4 glTF importer with numpy >= 1.24
path, out, fps = sys.argv[sys.argv.index("--") + 1:]
fps = float(fps)
bpy.ops.wm.read_factory_settings(use_empty=True)
sc = bpy.context.scene
if path.endswith(".glb"):  # glTF keys are in seconds: the scene's fps places them
    sc.render.fps = int(round(fps)); sc.render.fps_base = sc.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=path)
else:  # FBX carries its frame rate: the importer sets the scene's (from 24 here)
    sc.render.fps = 24
    bpy.ops.import_scene.fbx(filepath=path)
arms = [o for o in sc.objects if o.type == "ARMATURE"]
res = {"meshes": {o.name: len(o.data.vertices) for o in sc.objects if o.type == "MESH"},
       "cameras": [o.name for o in sc.objects if o.type == "CAMERA"], "armatures": {},
       "fps": sc.render.fps / sc.render.fps_base}
for a in arms:
    lo, hi = a.animation_data.action.frame_range
    frames = []
    for f in range(int(round(lo)), int(round(hi)) + 1):
        sc.frame_set(f)
        frames.append([list(a.matrix_world @ pb.head) for pb in a.pose.bones])
    res["armatures"][a.name] = {"bones": [pb.name for pb in a.pose.bones], "first": lo, "frames": frames}
json.dump(res, open(out, "w"))
"""


def _blender(args, timeout=300):
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", *args],
                       capture_output=True, text=True, timeout=timeout, env=_env("exe"))
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    return r


def _imported_joints(tmp_path, path, fps):
    script = tmp_path / "bones.py"
    script.write_text(BONES_SCRIPT)
    out = tmp_path / (Path(path).name + ".json")
    _blender(["--python", str(script), "--", str(path), str(out), str(fps)])
    return json.loads(out.read_text())


def _yup(p):
    p = np.asarray(p, np.float64)
    return np.stack((p[..., 0], p[..., 2], -p[..., 1]), -1)  # Blender z-up → y-up


def _check_import(res, J, n_vertices, name="person0"):
    a = res["armatures"][name]
    idx = [a["bones"].index(n) for n in SMPL_JOINT_NAMES]
    got = _yup(np.array(a["frames"])[:, idx])
    assert got.shape == J.shape, "frame count"
    err = np.abs(got - J).max()
    assert err < 1e-3, f"imported joints {err * 1000:.2f} mm from joints_world"
    assert list(res["meshes"].values()) == [n_vertices]
    assert res["cameras"], "the video camera is imported"


def _n_vertices():
    from htd_refine.body.mesh import load_mesh_asset

    return len(load_mesh_asset()["vertices"])


def test_blender_imports_glb(tmp_path):
    if BLENDER is None:
        pytest.skip("needs Blender (Debian: apt-get install blender python3-numpy)")
    p, seq, J = _npz(tmp_path)
    out = tmp_path / "m.glb"
    assert main(["export", str(p), "--to", "glb", "-o", str(out)]) == 0
    res = _imported_joints(tmp_path, out, FPS)
    _check_import(res, J, _n_vertices())


def _writer_args():
    if BPY_PYTHON:
        return ["--blender", BPY_PYTHON]
    return ["--blender", BLENDER]


def _fbx_unit_scale(path) -> float:
    """The UnitScaleFactor property of a binary FBX (its first double after the name)."""
    import struct

    data = Path(path).read_bytes()
    i = data.find(b"UnitScaleFactor")
    assert i > 0
    seg = data[i:i + 96]
    m = seg.index(b"D", len("UnitScaleFactor") + 8)
    return struct.unpack("<d", seg[m + 1:m + 9])[0]


def test_blender_imports_fbx(tmp_path):
    if BLENDER is None:
        pytest.skip("needs Blender (Debian: apt-get install blender python3-numpy)")
    p, seq, J = _npz(tmp_path)
    out = tmp_path / "m.fbx"
    assert main(["export", str(p), "--to", "fbx", "-o", str(out), *_writer_args()]) == 0
    res = _imported_joints(tmp_path, out, FPS)
    _check_import(res, J, _n_vertices())
    assert res["fps"] == pytest.approx(FPS)
    assert _fbx_unit_scale(out) == 1.0, "FBX in centimetres (UnitScaleFactor = cm per unit)"
    out = tmp_path / "mixamo.fbx"
    assert main(["export", str(p), "--to", "fbx", "--rig", "mixamo", "-o", str(out), *_writer_args()]) == 0
    res = _imported_joints(tmp_path, out, FPS)
    bones = res["armatures"]["person0"]["bones"]
    assert "mixamorig:Hips" in bones and "mixamorig:LeftUpLeg" in bones and len(bones) == 24


CAMERA_SCRIPT = r"""
import bpy, sys, json
from bpy_extras.object_utils import world_to_camera_view
out, frames = sys.argv[sys.argv.index("--") + 1:]
if bpy.data.filepath == "":
    raise SystemExit("no .blend open")
sc = bpy.context.scene
cam = sc.camera
w, h = sc.render.resolution_x, sc.render.resolution_y
res = {"fps": sc.render.fps / sc.render.fps_base, "range": [sc.frame_start, sc.frame_end], "size": [w, h],
       "background": [b.clip.filepath if b.clip else None for b in cam.data.background_images], "uv": {}}
for f in [int(x) for x in frames.split(",")]:
    sc.frame_set(f)
    for a in [o for o in sc.objects if o.type == "ARMATURE"]:
        uv = {}
        for pb in a.pose.bones:
            p = world_to_camera_view(sc, cam, a.matrix_world @ pb.head)
            uv[pb.name] = [p.x * w, (1 - p.y) * h]
        res["uv"].setdefault(str(f), {})[a.name] = uv
json.dump(res, open(out, "w"))
"""


def test_blend_camera_view_lies_on_the_video(tmp_path):
    if BLENDER is None and not BPY_PYTHON:
        pytest.skip("needs Blender (Debian: apt-get install blender) or a bpy Python ($HTD_REFINE_BPY_PYTHON)")
    from htd_refine.io.video import VideoWriter

    p, seq, J = _npz(tmp_path)
    video = tmp_path / "clip.mp4"
    with VideoWriter(video, fps=FPS, size=(720, 1280)) as w:
        for i in range(seq.num_frames):
            w.write(np.full((1280, 720, 3), 40 + 3 * i, np.uint8))
    out = tmp_path / "scene.blend"
    writer = ["--blender", BPY_PYTHON] if BPY_PYTHON else ["--blender", BLENDER]
    assert main(["export", str(p), "--to", "blend", "--video", str(video), "-o", str(out), *writer]) == 0
    script = tmp_path / "cam.py"
    script.write_text(CAMERA_SCRIPT)
    res_path = tmp_path / "cam.json"
    frames = "0,13,29,47"
    if BPY_PYTHON:  # a .blend from Blender 5 is read by Blender 5 (Blender 3.4 cannot open 5.x files)
        code = (f"import bpy,sys; bpy.ops.wm.open_mainfile(filepath={str(out)!r}); "
                f"sys.argv=['x','--',{str(res_path)!r},{frames!r}]; exec(open({str(script)!r}).read())")
        r = subprocess.run([BPY_PYTHON, "-c", code], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
    else:
        _blender([str(out), "--python", str(script), "--", str(res_path), frames])
    res = json.loads(res_path.read_text())
    assert res["fps"] == pytest.approx(FPS) and res["range"] == [0, seq.num_frames - 1] and res["size"] == [720, 1280]
    assert res["background"] and Path(res["background"][0]).name == "clip.mp4"
    for f, arms in res["uv"].items():
        f = int(f)
        uv = np.array([arms["person0"][n] for n in SMPL_JOINT_NAMES])
        pc = J[f] @ seq.R_w2c[f].T + seq.t_w2c[f]
        px = pc @ np.broadcast_to(seq.K, (seq.num_frames, 3, 3))[f].T
        px = px[:, :2] / px[:, 2:]
        err = np.abs(uv - px).max()
        assert err < 2.0, f"frame {f}: joints {err:.2f} px from the npz projection"


def test_glb_with_smpl_files_carries_their_mesh(tmp_path, capsys):
    from htd_refine.body.smpl import SMPLBody
    from tests.helpers.smpl_makers import synthetic_model_arrays

    model = tmp_path / "SMPL_TEST.npz"
    np.savez(model, **synthetic_model_arrays("smpl", num_vertices=7000))
    p, seq, _ = _npz(tmp_path)
    out = tmp_path / "smpl.glb"
    assert main(["export", str(p), "--to", "glb", "--body", "smpl", "--body-model", str(model), "-o", str(out)]) == 0
    doc, binary = read_glb(out)
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["attributes"]["POSITION"]]["count"] == 7000
    J = pose_sequence(SMPLBody(model, family="smpl"), seq).joints.numpy()
    names = [n["name"] for n in doc["nodes"]]
    W = _fk(doc, binary, names.index("person0"), 20)
    assert np.abs(np.array([W[names.index(n)][:3, 3] for n in SMPL_JOINT_NAMES]) - J[20]).max() < 1e-4
    # an SMPL body without its file is refused before any reading
    assert main(["export", str(p), "--to", "glb", "--body", "smplx", "-o", str(tmp_path / "x.glb")]) == 2
    assert "--body-model" in capsys.readouterr().err


def test_body_without_a_surface_is_refused(tmp_path):
    from htd_refine.body.base import BodyModel
    from htd_refine.core.errors import InputError
    from htd_refine.io.writers import write_scene

    class Sticks(BodyModel):  # a body with joints and no surface
        pass

    with pytest.raises(InputError, match="no surface mesh"):
        write_scene(tmp_path / "x.glb", [_seq()], "glb", body=Sticks())
    assert not (tmp_path / "x.glb").exists()
