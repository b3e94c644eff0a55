"""CMU ASF (skeleton) + AMC (motion) reader.

Format (Acclaim, as used by the CMU mocap database):

* ASF ``:units`` gives ``mass``, ``length`` and ``angle`` (deg|rad).  CMU's
  convention is that file lengths are in units of ``1/length`` inches
  (``length 0.45`` -> 1 unit = 1/0.45 in), so metres = value / length *
  0.0254 (0.056444 m per unit for CMU files).  Root translations in the AMC
  use the same unit.
* ``:root`` has ``order`` (the AMC channel order, e.g. ``TX TY TZ RX RY RZ``),
  ``axis`` (the rotation order, e.g. ``XYZ``), ``position`` and
  ``orientation``.
* each bone in ``:bonedata`` has ``direction`` (unit vector in the global
  rest frame), ``length``, ``axis ax ay az ORDER`` (the bone's local frame C,
  angles in ``angle`` units), optional ``dof`` (subset of rx ry rz, in AMC
  value order) and ``limits``.
* ``:hierarchy`` lists ``parent child child ...``.

Rotation order string ``XYZ`` means rotate about X first, then Y, then Z
about the fixed axes, i.e. the matrix ``Rz @ Ry @ Rx``.  Per frame, a bone's
local motion is ``L = C @ M @ C^-1`` with M built from its dof values in the
same axis order; globally ``G_b = G_parent @ L_b`` and the bone's tip is
``p_b = p_parent + length * G_b @ direction`` (so joint positions here are
bone end points; the root joint is the root position).  The world is y-up.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._rot import axis_rotation
from .clip import MocapClip

__all__ = ["AsfSkeleton", "parse_asf", "parse_amc", "load_asf_amc", "asf_unit_to_m"]

_INCH = 0.0254


@dataclass
class AsfBone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray  # degrees/radians as in file
    axis_order: str
    dof: list[str] = field(default_factory=list)


@dataclass
class AsfSkeleton:
    """Parsed ASF: bones (root first), parent map and units."""

    bones: dict[str, AsfBone]
    parent: dict[str, str]
    length_unit: float = 1.0
    angle_unit: str = "deg"
    root_order: list[str] = field(default_factory=lambda: ["TX", "TY", "TZ", "RX", "RY", "RZ"])
    root_axis: str = "XYZ"
    root_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    root_orientation: np.ndarray = field(default_factory=lambda: np.zeros(3))


def asf_unit_to_m(length_unit: float) -> float:
    """Metres per ASF length unit: ``(1/length) inch`` (CMU convention)."""
    return _INCH / length_unit


def _rot_from_order(angles: np.ndarray, order: str, radians: bool) -> np.ndarray:
    """(..., 3) angles for x, y, z -> matrices; order 'XYZ' -> Rz @ Ry @ Rx."""
    angles = np.asarray(angles, dtype=np.float64)
    if not radians:
        angles = np.deg2rad(angles)
    idx = {"X": 0, "Y": 1, "Z": 2}
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for a in order.upper():  # later axes multiply from the left (fixed axes)
        out = axis_rotation(a, angles[..., idx[a]]) @ out
    return out


def _sections(path: str, text: str) -> dict[str, list[list[str]]]:
    out: dict[str, list[list[str]]] = {}
    cur = None
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(":"):
            parts = line.split()
            cur = parts[0][1:].lower()
            out.setdefault(cur, [])
            if len(parts) > 1:
                out[cur].append(parts[1:])
        elif cur is None:
            raise ValueError(f"{path}: content before the first ':section'")
        else:
            out[cur].append(line.split())
    return out


def parse_asf(path: str | os.PathLike) -> AsfSkeleton:
    """Parse an ASF skeleton file (see module docstring for semantics)."""
    path = str(path)
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        sec = _sections(path, fh.read())
    for need in ("root", "bonedata", "hierarchy"):
        if need not in sec:
            raise ValueError(f"{path}: missing ':{need}' section")
    skel = AsfSkeleton(bones={}, parent={})
    for row in sec.get("units", []):
        if row[0] == "length":
            skel.length_unit = float(row[1])
        elif row[0] == "angle":
            skel.angle_unit = row[1].lower()
    for row in sec["root"]:
        key = row[0].lower()
        if key == "order":
            skel.root_order = [c.upper() for c in row[1:]]
        elif key == "axis":
            skel.root_axis = row[1].upper()
        elif key == "position":
            skel.root_position = np.array(row[1:4], dtype=float)
        elif key == "orientation":
            skel.root_orientation = np.array(row[1:4], dtype=float)
    skel.bones["root"] = AsfBone("root", np.zeros(3), 0.0, skel.root_orientation,
                                 skel.root_axis, [])
    _parse_bones(path, sec["bonedata"], skel)
    _parse_hierarchy(path, sec["hierarchy"], skel)
    return skel


def _parse_bones(path: str, rows: list[list[str]], skel: AsfSkeleton) -> None:
    cur: dict | None = None
    for row in rows:
        key = row[0].lower()
        if key == "begin":
            cur = {}
        elif key == "end":
            if cur is None or "name" not in cur:
                raise ValueError(f"{path}: bonedata entry without a name")
            try:
                bone = AsfBone(cur["name"], np.array(cur["direction"], dtype=float),
                               float(cur["length"]), np.array(cur["axis"][:3], dtype=float),
                               cur["axis"][3].upper() if len(cur["axis"]) > 3 else "XYZ",
                               [d.lower() for d in cur.get("dof", [])])
            except KeyError as exc:
                raise ValueError(f"{path}: bone '{cur['name']}' lacks field {exc}") from None
            skel.bones[bone.name] = bone
            cur = None
        elif cur is not None and key in ("id", "name", "direction", "length", "axis", "dof"):
            cur[key] = row[1] if key in ("id", "name", "length") else row[1:]
        # limits rows (and their continuation lines) are not needed for FK


def _parse_hierarchy(path: str, rows: list[list[str]], skel: AsfSkeleton) -> None:
    for row in rows:
        if row[0].lower() in ("begin", "end"):
            continue
        par = row[0]
        if par not in skel.bones:
            raise ValueError(f"{path}: hierarchy names unknown bone '{par}'")
        for child in row[1:]:
            if child not in skel.bones:
                raise ValueError(f"{path}: hierarchy names unknown bone '{child}'")
            skel.parent[child] = par


def parse_amc(path: str | os.PathLike) -> list[dict[str, np.ndarray]]:
    """Parse an AMC file into a list of frames ``{bone: values}``.

    Also returns angle units through the key ``'__radians__'`` in the first
    frame when the file declares ``:RADIANS``.
    """
    path = str(path)
    frames: list[dict[str, np.ndarray]] = []
    radians = False
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for n, raw in enumerate(fh, 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            if line.startswith(":"):
                radians = radians or line.upper().startswith(":RADIANS")
                continue
            parts = line.split()
            if len(parts) == 1 and parts[0].isdigit():
                frames.append({})
                continue
            if not frames:
                raise ValueError(f"{path}:{n}: bone values before the first frame number")
            try:
                frames[-1][parts[0]] = np.array(parts[1:], dtype=float)
            except ValueError:
                raise ValueError(f"{path}:{n}: non-numeric value for bone '{parts[0]}'") from None
    if not frames:
        raise ValueError(f"{path}: no frames")
    frames[0]["__radians__"] = np.array([1.0 if radians else 0.0])
    return frames


def _topo_bones(skel: AsfSkeleton) -> list[str]:
    order, todo = ["root"], ["root"]
    kids: dict[str, list[str]] = {}
    for c, p in skel.parent.items():
        kids.setdefault(p, []).append(c)
    while todo:
        b = todo.pop(0)
        for c in kids.get(b, []):
            order.append(c)
            todo.append(c)
    return order


def load_asf_amc(asf_path: str | os.PathLike, amc_path: str | os.PathLike,
                 fps: float = 120.0, unit_scale: float | None = None) -> MocapClip:
    """Load an ASF skeleton and AMC motion as a :class:`MocapClip`.

    ``fps``: AMC has no frame-rate field; CMU captured at 120 Hz.
    ``unit_scale``: metres per file unit; default from ``:units length``.
    Joint positions are bone tips (root: the root position), metres, y-up.
    """
    asf_path, amc_path = str(asf_path), str(amc_path)
    skel = parse_asf(asf_path)
    frames = parse_amc(amc_path)
    radians_amc = bool(frames[0].pop("__radians__")[0])
    rad = skel.angle_unit.startswith("rad")
    scale = asf_unit_to_m(skel.length_unit) if unit_scale is None else unit_scale
    names = _topo_bones(skel)
    t = len(frames)
    g_rot = np.empty((t, len(names), 3, 3))
    pos = np.empty((t, len(names), 3))
    local = np.empty((t, len(names), 3, 3))
    for k, name in enumerate(names):
        bone = skel.bones[name]
        c = _rot_from_order(bone.axis, bone.axis_order, rad)
        vals = _bone_values(amc_path, frames, name, skel, bone)
        if name == "root":
            trans, rot_xyz = vals
            m = _rot_from_order(rot_xyz, skel.root_axis, radians_amc)
            local[:, k] = c @ m @ c.T
            g_rot[:, k] = local[:, k]
            pos[:, k] = trans + skel.root_position
            continue
        m = _rot_from_order(vals, bone.axis_order, radians_amc)
        local[:, k] = c @ m @ c.T
        p = names.index(skel.parent[name])
        g_rot[:, k] = g_rot[:, p] @ local[:, k]
        pos[:, k] = pos[:, p] + bone.length * (g_rot[:, k] @ bone.direction)
    parents = np.array([-1] + [names.index(skel.parent[n]) for n in names[1:]])
    return MocapClip(name=Path(amc_path).stem, joint_names=names, parents=parents,
                     positions=pos * scale, fps=float(fps), source=amc_path, skeleton="cmu_asf",
                     local_rotations=local,
                     meta={"asf": asf_path, "unit_scale": scale})


def _bone_values(path: str, frames: list[dict[str, np.ndarray]], name: str,
                 skel: AsfSkeleton, bone: AsfBone):
    """Per-frame dof values: root -> (trans (T,3), rot (T,3)); bones -> (T,3) xyz."""
    t = len(frames)
    if name == "root":
        trans, rot = np.zeros((t, 3)), np.zeros((t, 3))
        chans = skel.root_order
        for f, fr in enumerate(frames):
            v = fr.get("root")
            if v is None or len(v) != len(chans):
                raise ValueError(f"{path}: frame {f + 1}: root needs {len(chans)} values")
            for ch, x in zip(chans, v):
                (trans if ch[0] == "T" else rot)[f, "XYZ".index(ch[1])] = x
        return trans, rot
    out = np.zeros((t, 3))
    if not bone.dof:
        return out
    cols = ["xyz".index(d[1]) for d in bone.dof if d[0] == "r"]
    for f, fr in enumerate(frames):
        v = fr.get(name)
        if v is None:
            continue  # bones absent from a frame keep their rest pose
        if len(v) != len(bone.dof):
            raise ValueError(f"{path}: frame {f + 1}: bone '{name}' has {len(v)} values, "
                             f"dof lists {len(bone.dof)}")
        rv = [x for d, x in zip(bone.dof, v) if d[0] == "r"]
        out[f, cols] = rv
    return out
