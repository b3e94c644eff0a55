"""glTF 2.0 binary (``.glb``) export: skinned body, skeleton, animation and the video camera.

Written on numpy by this module (no extra dependency); Khronos's validator reports no errors on it
(``tests/test_export_gltf.py``). Content, in glTF's own conventions (metres, y up, right-handed: the
world of htd-refine unchanged):

* per person: a skin of the body's joints (24 for SMPL and the open body, 22 for SMPL-H / SMPL-X)
  named after the rig (:mod:`.rig`), rest pose = the body's T-pose, and a skinned mesh (the open
  body's surface or the user's SMPL-family mesh, :mod:`htd_refine.body.mesh`) for the person's shape;
* one animation at the motion's fps (keys at ``frame / fps`` s, LINEAR): per-joint local rotations
  (SMPL's own, the rest pose being SMPL's) and the pelvis translation (``transl + J_0``);
* the video camera (``video_camera``) as an animated node: position = camera centre, rotation =
  camera-to-world with OpenCV's axes turned to glTF's (looking down −z, y up); intrinsics as
  ``yfov`` and ``aspectRatio`` (glTF has no principal point nor animated intrinsics: the first frame's
  K; the full K per frame, the image size and the fps are in the camera node's ``extras``).

Every person of a several-person file goes into the one file, each under a node ``person<track>``.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Sequence

import numpy as np

from ...conventions import SMPL_PARENTS
from .rig import bone_names

#: Base colours of the people (linear RGB), cycled.
COLOURS = ((0.20, 0.45, 0.85), (0.85, 0.40, 0.20), (0.25, 0.65, 0.35), (0.65, 0.30, 0.70))
FLOAT, USHORT, UBYTE, UINT = 5126, 5123, 5121, 5125


class _Bin:
    """The binary chunk and the accessors / buffer views that point into it."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, ctype: int, atype: str, target=None, minmax: bool = False) -> int:
        a = np.ascontiguousarray(array)
        data = a.tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target:
            view["target"] = target
        self.chunks.append(data)
        self.size += len(data)
        pad = (-self.size) % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        self.views.append(view)
        acc = {"bufferView": len(self.views) - 1, "componentType": ctype, "count": int(a.shape[0]), "type": atype}
        if minmax:
            flat = a.reshape(a.shape[0], -1)
            acc["min"] = [float(v) for v in flat.min(0)]
            acc["max"] = [float(v) for v in flat.max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _continuous(q: np.ndarray) -> np.ndarray:
    """(T,4) quaternions with each one's sign chosen nearest the previous one (LINEAR keys take the short way)."""
    q = q.copy()
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    return q


def _quats(R: np.ndarray) -> np.ndarray:
    """(T,3,3) rotations → (T,4) unit quaternions x, y, z, w, sign-continuous in time.

    Numpy (the largest-component method, as scipy's ``Rotation.from_matrix``): scipy's import alone costs
    about a second, most of ``export --to glb``'s start-up."""
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    choice = np.argmax(np.stack((R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr), 1), 1)
    q = np.empty((len(R), 4))
    for i in range(3):
        s = choice == i
        j, k = (i + 1) % 3, (i + 2) % 3
        q[s, i] = 1 - tr[s] + 2 * R[s, i, i]
        q[s, j] = R[s, j, i] + R[s, i, j]
        q[s, k] = R[s, k, i] + R[s, i, k]
        q[s, 3] = R[s, k, j] - R[s, j, k]
    s = choice == 3
    q[s] = np.stack((R[s, 2, 1] - R[s, 1, 2], R[s, 0, 2] - R[s, 2, 0], R[s, 1, 0] - R[s, 0, 1], 1 + tr[s]), 1)
    return _continuous(q / np.linalg.norm(q, axis=1, keepdims=True))


def _quats_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """(T,3) axis-angle (rad) → (T,4) unit quaternions x, y, z, w, sign-continuous in time."""
    rv = np.asarray(rv, np.float64).reshape(-1, 3)
    theta = np.linalg.norm(rv, axis=1)
    small = theta < 1e-6
    scale = np.where(small, 0.5 - theta ** 2 / 48, np.sin(theta / 2) / np.where(small, 1.0, theta))
    return _continuous(np.concatenate((rv * scale[:, None], np.cos(theta / 2)[:, None]), 1))


def local_rotations(seq, num_joints: int) -> np.ndarray:
    """(T,J,4) local joint quaternions (x, y, z, w) of a sequence (root = global orientation)."""
    T = seq.num_frames
    pose = np.zeros((T, num_joints, 3))
    pose[:, 0] = seq.global_orient
    bp = np.asarray(seq.body_pose, np.float64).reshape(T, -1, 3)[:, :num_joints - 1]
    pose[:, 1:1 + bp.shape[1]] = bp
    return np.stack([_quats_from_rotvec(pose[:, j]) for j in range(num_joints)], axis=1)


def frame_times(seq) -> np.ndarray:
    """Key times (s): video frame index / fps (tracks that start late keep their place)."""
    frames = seq.meta.get("frames") if isinstance(seq.meta, dict) else None
    f = (
        np.asarray(frames, np.float64)
        if frames is not None and len(frames) == seq.num_frames
        else np.arange(seq.num_frames)
    )
    return (f / float(seq.fps)).astype(np.float32)


def camera_pose_gl(R_w2c: np.ndarray, t_w2c: np.ndarray):
    """Camera node translation (T,3) and rotation (T,4 xyzw) in glTF's camera axes (−z forward, +y up)."""
    R = np.asarray(R_w2c, np.float64)
    C = -np.einsum("tji,tj->ti", R, np.asarray(t_w2c, np.float64))
    R_c2w = np.swapaxes(R, 1, 2) @ np.diag([1.0, -1.0, -1.0])
    return C, _quats(R_c2w)


def camera_intrinsics(seq):
    """(K (T,3,3), (width, height)) of a sequence, with the image size from the principal point if absent."""
    K = np.asarray(seq.K, np.float64)
    K = np.broadcast_to(K, (seq.num_frames, 3, 3)) if K.ndim == 2 else K
    if seq.image_size is not None:
        w, h = (int(v) for v in seq.image_size)
    else:
        w, h = int(round(2 * K[0, 0, 2])), int(round(2 * K[0, 1, 2]))
    return K, (w, h)


def person_rig(seq, body=None):
    """(mesh, number of joints, rest joints (J,3)) of one person: ``body``'s surface, or with None the open
    body of the sequence's family (computed without torch: ``export --to glb`` never imports it)."""
    from ...body.mesh import open_skinned_mesh, skinned_mesh

    mesh = open_skinned_mesh(seq.family, seq.betas) if body is None else skinned_mesh(body, seq.betas)
    J = mesh.rest_joints.shape[0]
    return mesh, J, mesh.rest_joints


def _video_camera(
    lead, buf, nodes: list, samplers: list, channels: list, scene_nodes: list, t0: np.ndarray, fps: float
) -> list:
    """The video camera of ``lead`` as a glTF camera node animated over times ``t0`` (s), appended to the
    document's lists; returns the ``cameras`` entries (none without extrinsics or intrinsics)."""
    cams = []
    if lead.R_w2c is not None and lead.K is not None:
        K, (w_px, h_px) = camera_intrinsics(lead)
        C, q = camera_pose_gl(lead.R_w2c, lead.t_w2c)
        cams.append(
            {
                "name": "video_camera",
                "type": "perspective",
                "perspective": {
                    "yfov": float(2 * np.arctan(h_px / (2 * K[0, 1, 1]))),
                    "aspectRatio": float(w_px / h_px),
                    "znear": 0.01,
                    "zfar": 1000.0,
                },
            }
        )
        nodes.append(
            {
                "name": "video_camera",
                "camera": 0,
                "translation": [float(v) for v in C[0]],
                "rotation": [float(v) for v in q[0]],
                "extras": {
                    "K": np.round(K, 4).tolist() if len(K) < 20000 else np.round(K[0], 4).tolist(),
                    "image_size": [w_px, h_px],
                    "fps": fps,
                    "opencv_axes": "x right, y down, z forward",
                },
            }
        )
        cam_node = len(nodes) - 1
        scene_nodes.append(cam_node)
        t_acc = buf.add(t0[:, None], FLOAT, "SCALAR", minmax=True)
        samplers.append(
            {"input": t_acc, "output": buf.add(C.astype(np.float32), FLOAT, "VEC3"), "interpolation": "LINEAR"}
        )
        channels.append({"sampler": len(samplers) - 1, "target": {"node": cam_node, "path": "translation"}})
        samplers.append(
            {"input": t_acc, "output": buf.add(q.astype(np.float32), FLOAT, "VEC4"), "interpolation": "LINEAR"}
        )
        channels.append({"sampler": len(samplers) - 1, "target": {"node": cam_node, "path": "rotation"}})
    return cams


def _mesh_accessors(buf, mesh, J: int):
    """(attributes, index accessor) of one skinned mesh: positions, normals, 4 joints and weights, faces."""
    from ...body.mesh import vertex_normals

    v = mesh.vertices.astype(np.float32)
    w = mesh.joint_weights.astype(np.float32)
    w[:, 0] += 1.0 - w.sum(1)  # exact float32 normalisation (the validator checks it)
    w = np.where(w > 0, w, 0.0).astype(np.float32)
    jidx = np.where(w > 0, mesh.joint_indices, 0)  # glTF: unused influences point at joint 0
    attrs = {
        "POSITION": buf.add(v, FLOAT, "VEC3", 34962, minmax=True),
        "NORMAL": buf.add(vertex_normals(mesh.vertices, mesh.faces).astype(np.float32), FLOAT, "VEC3", 34962),
        "JOINTS_0": buf.add(
            jidx.astype(np.uint8 if J < 256 else np.uint16), UBYTE if J < 256 else USHORT, "VEC4", 34962
        ),
        "WEIGHTS_0": buf.add(w, FLOAT, "VEC4", 34962),
    }
    big = mesh.num_vertices >= 65535
    ind = buf.add(
        mesh.faces.astype(np.uint32 if big else np.uint16).ravel(), UINT if big else USHORT, "SCALAR", 34963
    )
    return attrs, ind


def _material(track, k: int) -> dict:
    """The body material of person ``k`` (its colour)."""
    return {
        "name": f"person{track}_skin_material",
        "pbrMetallicRoughness": {
            "baseColorFactor": [*COLOURS[k % len(COLOURS)], 1.0],
            "metallicFactor": 0.0,
            "roughnessFactor": 0.7,
        },
    }


def glb_document(people: Sequence, *, body=None, rig: str = "smpl", camera: bool = True):
    """(glTF JSON dict, binary chunk bytes) for ``people`` (MotionSequence list)."""

    fps = float(people[0].fps)
    buf = _Bin()
    nodes: list[dict] = []
    meshes, skins, materials, samplers, channels = [], [], [], [], []
    scene_nodes: list[int] = []
    t_all = [frame_times(p) for p in people]
    for k, seq in enumerate(people):
        mesh, J, rest = person_rig(seq, body)
        names = bone_names(rig, J)
        parents = SMPL_PARENTS[:J]
        track = seq.meta.get("track", k) if isinstance(seq.meta, dict) else k
        base = len(nodes)
        person = {"name": f"person{track}", "children": [base + 1]}
        nodes.append(person)
        for j in range(J):
            off = rest[j] - (rest[parents[j]] if parents[j] >= 0 else 0.0)
            node = {"name": names[j], "translation": [float(v) for v in off]}
            kids = [base + 1 + c for c in range(J) if parents[c] == j]
            if kids:
                node["children"] = kids
            nodes.append(node)
        joint_nodes = list(range(base + 1, base + 1 + J))
        ibm = np.tile(np.eye(4, dtype=np.float32), (J, 1, 1))
        ibm[:, :3, 3] = -rest
        ibm_acc = buf.add(ibm.transpose(0, 2, 1).reshape(J, 16), FLOAT, "MAT4")  # column-major
        skins.append(
            {"name": f"person{track}_skin", "joints": joint_nodes, "skeleton": base + 1, "inverseBindMatrices": ibm_acc}
        )
        attrs, ind = _mesh_accessors(buf, mesh, J)
        materials.append(_material(track, k))
        meshes.append(
            {"name": f"person{track}_body", "primitives": [{"attributes": attrs, "indices": ind, "material": k}]}
        )
        nodes.append({"name": f"person{track}_body", "mesh": k, "skin": k})
        scene_nodes += [base, len(nodes) - 1]

        # animation
        t_acc = buf.add(t_all[k][:, None], FLOAT, "SCALAR", minmax=True)
        buf.accessors[t_acc]["type"] = "SCALAR"
        root = np.asarray(seq.transl, np.float64) + rest[0]
        samplers.append(
            {"input": t_acc, "output": buf.add(root.astype(np.float32), FLOAT, "VEC3"), "interpolation": "LINEAR"}
        )
        channels.append({"sampler": len(samplers) - 1, "target": {"node": base + 1, "path": "translation"}})
        q = local_rotations(seq, J).astype(np.float32)
        for j in range(J):
            samplers.append({"input": t_acc, "output": buf.add(q[:, j], FLOAT, "VEC4"), "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": base + 1 + j, "path": "rotation"}})

    doc = {"asset": {"version": "2.0", "generator": "htd-refine"}, "scene": 0}
    cams = _video_camera(people[0], buf, nodes, samplers, channels, scene_nodes, t_all[0], fps) if camera else []
    n_frames = max(len(t) for t in t_all)
    doc.update(
        {
            "scenes": [
                {
                    "name": "htd-refine",
                    "nodes": scene_nodes,
                    "extras": {"fps": fps, "frames": int(n_frames), "units": "metres, y up"},
                }
            ],
            "nodes": nodes,
            "meshes": meshes,
            "skins": skins,
            "materials": materials,
            "animations": [{"name": "motion", "samplers": samplers, "channels": channels}],
            "accessors": buf.accessors,
            "bufferViews": buf.views,
            "buffers": [{"byteLength": buf.size}],
        }
    )
    if cams:
        doc["cameras"] = cams
    return doc, b"".join(buf.chunks)


def glb_bytes(doc: dict, binary: bytes) -> bytes:
    """Pack a glTF JSON dict and its binary chunk into GLB bytes."""
    js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    js += b" " * ((-len(js)) % 4)
    binary = binary + b"\0" * ((-len(binary)) % 4)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return (
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + struct.pack("<I4s", len(binary), b"BIN\0")
        + binary
    )


def read_glb(path) -> tuple[dict, bytes]:
    """(JSON dict, binary chunk) of a GLB file."""
    data = Path(path).read_bytes()
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2:
        raise ValueError(f"{path}: not a glTF 2.0 binary")
    n, kind = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20 : 20 + n])
    off = 20 + n
    binary = b""
    if off < len(data):
        m, kind = struct.unpack_from("<I4s", data, off)
        binary = data[off + 8 : off + 8 + m]
    return doc, binary


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    """The data of accessor ``index`` (tightly packed views, as this writer makes them)."""
    a = doc["accessors"][index]
    v = doc["bufferViews"][a["bufferView"]]
    dt = {FLOAT: np.float32, USHORT: np.uint16, UBYTE: np.uint8, UINT: np.uint32}[a["componentType"]]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
    arr = np.frombuffer(binary, dt, count=a["count"] * n, offset=v["byteOffset"] + a.get("byteOffset", 0))
    return arr.reshape(a["count"], n) if n > 1 else arr


def export_glb(path, people, *, body=None, rig: str = "smpl", camera: bool = True) -> Path:
    """Write one or several people (MotionSequence or a list) as a GLB file (atomically)."""
    from ..atomic import atomic_path

    people = list(people) if isinstance(people, (list, tuple)) else [people]
    doc, binary = glb_document(people, body=body, rig=rig, camera=camera)
    data = glb_bytes(doc, binary)
    with atomic_path(path, suffix=".glb") as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)
