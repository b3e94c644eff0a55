"""BVH reader (any channel layout) and writer.

Channel semantics (Biovision convention): a joint's rotation channels are
intrinsic rotations applied in the listed order, so for channels
``c1 c2 c3`` the local rotation is ``R = R_c1 @ R_c2 @ R_c3`` (angles in
degrees).  Position channels, where present, replace the matching component
of the joint's OFFSET (this is how Bandai's 6-channel joints and the usual
6-channel root behave).  The joint's global transform is
``G_j = G_parent @ [R_j | t_j]``.

Units.  BVH has no unit field, so the scale to metres is chosen per source
(:data:`UNIT_SCALE`, keyed by skeleton tag) or, for unknown sources, from the
body size of the first frame (:func:`guess_unit_scale`):

=============  ===========  =====================================================
tag            scale        why
=============  ===========  =====================================================
bandai         0.01         Bandai Namco BVH are in centimetres.
cmu            0.056444     CMU units: 1 unit = (1/0.45) inch -> x 2.54/100 m.
bvh-generic    auto         from the first-frame body extent (cm, m, mm, in, CMU).
=============  ===========  =====================================================
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._rot import axis_rotation, forward_kinematics
from .clip import MocapClip

__all__ = [
    "UNIT_SCALE",
    "CMU_UNIT_TO_M",
    "BvhSkeleton",
    "parse_bvh",
    "load_bvh",
    "write_bvh",
    "guess_unit_scale",
    "euler_channels_to_matrix",
]

#: CMU length unit in metres: ASF ``length 0.45`` -> 1 unit = 1/0.45 inch.
CMU_UNIT_TO_M = (1.0 / 0.45) * 2.54 / 100.0

#: per-source unit scale to metres, keyed by skeleton tag
UNIT_SCALE: dict[str, float] = {"bandai": 0.01, "cmu": CMU_UNIT_TO_M}

_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_ROT = {"Xrotation": "x", "Yrotation": "y", "Zrotation": "z"}


@dataclass
class BvhSkeleton:
    """The HIERARCHY part of a BVH file (file units, not scaled)."""

    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[list[str]] = field(default_factory=list)
    is_end_site: list[bool] = field(default_factory=list)


def _tokens(text: str) -> list[str]:
    return text.replace("{", " { ").replace("}", " } ").split()


def parse_bvh(path: str | os.PathLike) -> tuple[BvhSkeleton, np.ndarray, float]:
    """Parse a BVH file.

    Returns (skeleton, motion (T, C) channel values in file units/degrees,
    frame_time seconds).  End Sites are kept as channel-less joints.
    """
    path = str(path)
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    head, sep, motion = text.partition("MOTION")
    if not sep:
        raise ValueError(f"{path}: no MOTION section")
    skel = _parse_hierarchy(path, _tokens(head))
    values, frame_time = _parse_motion(path, motion, sum(len(c) for c in skel.channels))
    return skel, values, frame_time


def _parse_hierarchy(path: str, tok: list[str]) -> BvhSkeleton:
    skel = BvhSkeleton()
    if not tok or tok[0] != "HIERARCHY":
        raise ValueError(f"{path}: file does not start with HIERARCHY")
    i, stack = 1, []
    while i < len(tok):
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            name = tok[i + 1]
            i += 2
            _add_joint(skel, name, stack[-1] if stack else -1, end=False)
        elif t == "End":  # "End Site"
            parent = stack[-1] if stack else -1
            i += 2
            _add_joint(skel, f"{skel.names[parent]}_end", parent, end=True)
        elif t == "{":
            stack.append(len(skel.names) - 1)
            i += 1
        elif t == "}":
            if not stack:
                raise ValueError(f"{path}: unbalanced '}}' in HIERARCHY")
            stack.pop()
            i += 1
        elif t == "OFFSET":
            try:
                skel.offsets[-1] = [float(x) for x in tok[i + 1:i + 4]]
            except (ValueError, IndexError):
                raise ValueError(f"{path}: bad OFFSET for joint '{skel.names[-1]}'") from None
            i += 4
        elif t == "CHANNELS":
            n = int(tok[i + 1])
            chans = tok[i + 2:i + 2 + n]
            bad = [c for c in chans if c not in _POS and c not in _ROT]
            if bad or len(chans) != n:
                raise ValueError(f"{path}: joint '{skel.names[-1]}': bad CHANNELS {chans}")
            skel.channels[-1] = chans
            i += 2 + n
        else:
            raise ValueError(f"{path}: unexpected token '{t}' in HIERARCHY")
    if stack:
        raise ValueError(f"{path}: unbalanced '{{' in HIERARCHY")
    if not skel.names:
        raise ValueError(f"{path}: HIERARCHY has no joints")
    return skel


def _add_joint(skel: BvhSkeleton, name: str, parent: int, end: bool) -> None:
    skel.names.append(name)
    skel.parents.append(parent)
    skel.offsets.append([0.0, 0.0, 0.0])
    skel.channels.append([])
    skel.is_end_site.append(end)


def _parse_motion(path: str, motion: str, n_chan: int) -> tuple[np.ndarray, float]:
    lines = motion.strip().splitlines()
    try:
        n_frames = int(lines[0].split(":")[1])
        if not lines[1].strip().startswith("Frame Time"):
            raise IndexError
        frame_time = float(lines[1].split(":")[1])
    except (IndexError, ValueError):
        raise ValueError(f"{path}: MOTION needs 'Frames:' and 'Frame Time:' lines") from None
    if frame_time <= 0:
        raise ValueError(f"{path}: Frame Time must be positive, got {frame_time}")
    body = " ".join(lines[2:]).split()
    try:
        values = np.array(body, dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: non-numeric value in MOTION data") from None
    if n_chan == 0:
        values = np.zeros((n_frames, 0))
    elif values.size % n_chan:
        raise ValueError(f"{path}: {values.size} motion values is not a multiple of "
                         f"{n_chan} channels")
    else:
        values = values.reshape(-1, n_chan)
    if values.shape[0] < n_frames:
        raise ValueError(f"{path}: header says {n_frames} frames, found {values.shape[0]}")
    return values[:n_frames], frame_time


def euler_channels_to_matrix(channels: list[str], degrees: np.ndarray) -> np.ndarray:
    """Local rotation from rotation channels (intrinsic, listed order).

    ``channels`` are the rotation channel names in file order, ``degrees``
    (T, len(channels)).  Returns (T, 3, 3) = R_c1 @ R_c2 @ ... .
    """
    t = degrees.shape[0]
    out = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
    for k, ch in enumerate(channels):
        out = out @ axis_rotation(_ROT[ch], np.deg2rad(degrees[:, k]))
    return out


def _local_transforms(skel: BvhSkeleton, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T,J,3,3) local rotations and (T,J,3) local translations, file units."""
    t, j = values.shape[0], len(skel.names)
    rot = np.broadcast_to(np.eye(3), (t, j, 3, 3)).copy()
    trans = np.broadcast_to(np.asarray(skel.offsets, dtype=np.float64), (t, j, 3)).copy()
    col = 0
    for k, chans in enumerate(skel.channels):
        rot_names, rot_cols = [], []
        for c in chans:
            if c in _POS:
                trans[:, k, _POS[c]] = values[:, col]
            else:
                rot_names.append(c)
                rot_cols.append(col)
            col += 1
        if rot_names:
            rot[:, k] = euler_channels_to_matrix(rot_names, values[:, rot_cols])
    return rot, trans


def guess_unit_scale(extent: float) -> float:
    """Scale to metres from a body's largest bounding-box side in file units.

    Human bodies are 1-2.2 m tall; the ranges below do not overlap for the
    units seen in practice (m, CMU ~30 units, inches ~70, cm ~170, mm).
    """
    if extent <= 0 or not np.isfinite(extent):
        return 1.0
    for lo, hi, scale in ((0.5, 3.0, 1.0), (12.0, 45.0, CMU_UNIT_TO_M),
                          (45.0, 100.0, 0.0254), (100.0, 300.0, 0.01),
                          (500.0, 3000.0, 0.001)):
        if lo <= extent < hi:
            return scale
    return 1.0


def _skeleton_tag(path: str, skel: BvhSkeleton) -> str:
    low = path.lower().replace("\\", "/")
    if skel.names[0] == "joint_Root" or "bandai" in low:
        return "bandai"
    if "cmu" in low or {"LHipJoint", "RHipJoint"} <= set(skel.names):
        return "cmu"
    return "bvh-generic"


def load_bvh(path: str | os.PathLike, *, skeleton: str | None = None,
             unit_scale: float | None = None, include_end_sites: bool = False,
             drop_static_root: bool = True) -> MocapClip:
    """Load a BVH file as a :class:`MocapClip` (metres, y-up as in the file).

    ``skeleton`` overrides the tag detected from the path/joint names;
    ``unit_scale`` overrides the table/auto unit choice.  End Sites are
    dropped unless ``include_end_sites`` (then named ``<parent>_end``).
    With ``drop_static_root`` a dummy root is removed so its only child
    becomes the root: Bandai's ``joint_Root`` (mostly static, but a few clips
    such as dash_normal_001 translate it) or any root whose channels and
    offset are all zero.  Its transform is folded into the child's local
    rotation/translation, so global positions do not change.
    """
    path = str(path)
    skel, values, frame_time = parse_bvh(path)
    tag = skeleton or _skeleton_tag(path, skel)
    rot, trans = _local_transforms(skel, values)
    g_rot, g_pos = forward_kinematics(np.asarray(skel.parents), rot, trans)
    if unit_scale is None:
        unit_scale = UNIT_SCALE.get(tag)
        how = "table"
        if unit_scale is None:
            ext = float(np.max(np.ptp(g_pos[0], axis=0))) if len(g_pos) else 0.0
            unit_scale, how = guess_unit_scale(ext), "auto"
    else:
        how = "given"
    keep = [k for k in range(len(skel.names)) if include_end_sites or not skel.is_end_site[k]]
    dropped_root = drop_static_root and _is_dummy_root(skel, values, tag)
    if dropped_root:
        keep = keep[1:]
        # fold the dummy's transform into its child, which becomes the root
        child = skel.parents.index(0)
        rot[:, child] = g_rot[:, child]
        trans[:, child] = g_pos[:, child]
    remap = {old: new for new, old in enumerate(keep)}
    parents = np.array([remap.get(skel.parents[k], -1) for k in keep])
    offsets = np.asarray(skel.offsets)[keep] * unit_scale
    return MocapClip(
        name=Path(path).stem,
        joint_names=[skel.names[k] for k in keep],
        parents=parents,
        positions=g_pos[:, keep] * unit_scale,
        fps=_snap_fps(1.0 / frame_time),
        source=path,
        skeleton=tag,
        local_rotations=rot[:, keep],
        offsets=offsets,
        meta={"unit_scale": unit_scale, "unit_scale_from": how, "frame_time": frame_time,
              "channels": [skel.channels[k] for k in keep], "dropped_root": dropped_root,
              # local translations differ from offsets where position channels exist
              "local_translations": trans[:, keep] * unit_scale},
    )


def _is_dummy_root(skel: BvhSkeleton, values: np.ndarray, tag: str) -> bool:
    n_root_children = sum(1 for p in skel.parents if p == 0)
    n = len(skel.channels[0])
    if n_root_children != 1 or len(skel.names) < 2:
        return False
    if tag == "bandai" and skel.names[0] == "joint_Root":
        return True
    return (not np.any(np.abs(skel.offsets[0]) > 1e-9)
            and (n == 0 or not np.any(np.abs(values[:, :n]) > 1e-9)))


def _snap_fps(fps: float) -> float:
    """Frame Time is printed with few digits (0.0333333); snap to integers."""
    r = round(fps)
    return float(r) if r > 0 and abs(fps - r) < 1e-3 * r else float(fps)


def _dfs_order(parents: np.ndarray) -> list[int]:
    children: dict[int, list[int]] = {}
    roots = []
    for k, p in enumerate(parents):
        (roots if p < 0 else children.setdefault(int(p), [])).append(k)
    if len(roots) != 1:
        raise ValueError(f"BVH needs exactly one root, got {len(roots)}")
    order, stack = [], [roots[0]]
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed(children.get(k, [])))
    if len(order) != len(parents):
        raise ValueError("parents do not form a tree")
    return order


def write_bvh(path: str | os.PathLike, joint_names: list[str], parents: np.ndarray,
              offsets: np.ndarray, root_positions: np.ndarray, local_rotations: np.ndarray,
              fps: float, order: str = "ZXY", *, precision: int = 6) -> None:
    """Write a BVH file atomically (temp file + ``os.replace``).

    The root gets ``Xposition Yposition Zposition`` + 3 rotation channels,
    other joints 3 rotation channels, all in intrinsic ``order`` (e.g.
    'ZXY' -> ``Zrotation Xrotation Yrotation``, R = Rz @ Rx @ Ry).  Leaves get
    a zero-length End Site.  Joints are written in depth-first order (the
    reader returns them in that order).  Units are whatever ``offsets`` and
    ``root_positions`` use; ``local_rotations`` is (T, J, 3, 3).
    """
    from scipy.spatial.transform import Rotation

    parents = np.asarray(parents)
    offsets = np.asarray(offsets, dtype=np.float64)
    root_positions = np.asarray(root_positions, dtype=np.float64)
    local_rotations = np.asarray(local_rotations, dtype=np.float64)
    order = order.upper()
    j = len(joint_names)
    t = local_rotations.shape[0]
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"{path}: rotation order must be a permutation of XYZ, got {order!r}")
    if offsets.shape != (j, 3) or local_rotations.shape != (t, j, 3, 3) \
            or root_positions.shape != (t, 3):
        raise ValueError(f"{path}: inconsistent shapes offsets {offsets.shape}, "
                         f"rotations {local_rotations.shape}, root {root_positions.shape}")
    dfs = _dfs_order(parents)
    rot_ch = " ".join(f"{a}rotation" for a in order)
    fmt = f"{{:.{precision}f}}"
    children = {k: [c for c in range(j) if parents[c] == k] for k in range(j)}

    lines = ["HIERARCHY"]

    def emit(k: int, depth: int) -> None:
        ind = "  " * depth
        kind = "ROOT" if parents[k] < 0 else "JOINT"
        lines.append(f"{ind}{kind} {joint_names[k]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET " + " ".join(fmt.format(v) for v in offsets[k]))
        if parents[k] < 0:
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition {rot_ch}")
        else:
            lines.append(f"{ind}  CHANNELS 3 {rot_ch}")
        for c in children[k]:
            emit(c, depth + 1)
        if not children[k]:
            lines.append(f"{ind}  End Site")
            lines.append(f"{ind}  {{")
            lines.append(f"{ind}    OFFSET 0 0 0")
            lines.append(f"{ind}  }}")
        lines.append(f"{ind}}}")

    emit(dfs[0], 0)
    eul = Rotation.from_matrix(local_rotations[:, dfs].reshape(-1, 3, 3)).as_euler(
        order, degrees=True).reshape(t, j * 3)
    data = np.concatenate([root_positions, eul], axis=1)
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [" ".join(fmt.format(v) for v in row) for row in data]
    _atomic_write_text(path, "\n".join(lines) + "\n")


def _atomic_write_text(path: str | os.PathLike, text: str) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
