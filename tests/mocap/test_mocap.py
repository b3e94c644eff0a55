"""Tests for htd_refine.mocap loaders, on tiny synthetic files written here."""

import collections
import json
import os

import numpy as np
import pytest

from htd_refine.data import data_dir
from htd_refine.mocap import (
    CMU_UNIT_TO_M,
    DEEPMIMIC_OFFSETS,
    MocapClip,
    clean_glitches,
    find_clips,
    load_ase,
    load_asf_amc,
    load_bvh,
    load_clip,
    load_deepmimic,
    load_pool,
    resample_clip,
    write_bvh,
)
from htd_refine.mocap._rot import forward_kinematics

# ---------------------------------------------------------------- BVH


def _bvh(joints_text: str, frames: list[list[float]], frame_time: float = 1 / 30) -> str:
    rows = "\n".join(" ".join(str(v) for v in f) for f in frames)
    return (f"HIERARCHY\n{joints_text}\nMOTION\nFrames: {len(frames)}\n"
            f"Frame Time: {frame_time}\n{rows}\n")


def test_bvh_channel_order_hand_computed(tmp_path):
    # R = Rz(90) @ Rx(90) (listed order, intrinsic).  Rx(90) sends the child
    # offset +y to +z and Rz keeps +z: child at (0, 0, 1).  The reverse
    # product Rx @ Rz would give (-1, 0, 0).
    text = _bvh("""ROOT a
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT b
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}""", [[0, 0, 0, 90, 90, 0, 0, 0, 0]])
    path = tmp_path / "order.bvh"
    path.write_text(text)
    clip = load_bvh(path, unit_scale=1.0)
    assert clip.joint_names == ["a", "b"]
    np.testing.assert_allclose(clip.positions[0, 1], [0, 0, 1], atol=1e-12)
    with_end = load_bvh(path, unit_scale=1.0, include_end_sites=True)
    assert with_end.joint_names == ["a", "b", "b_end"]
    # b has identity rotation; the end site is 1 further along R_a @ +y = +z
    np.testing.assert_allclose(with_end.positions[0, 2], [0, 0, 2], atol=1e-12)


BANDAI_STYLE = """ROOT joint_Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 5 95 -400
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Spine
    {
      OFFSET 10 0 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0
      }
    }
  }
}"""


def test_bvh_bandai_six_channel_joints(tmp_path):
    # Position channels replace OFFSET: Hips at (10, 90, 5) cm, not the offset.
    f0 = [0, 0, 0, 0, 0, 0, 10, 90, 5, 0, 0, 0, 10, 0, 0, 0, 0, 0]
    # frame 1: Hips yaw +90 (about y) sends Spine's (10,0,0) to (0,0,-10);
    # the dummy root translates +100 cm in z, which must carry through.
    f1 = [0, 0, 100, 0, 0, 0, 10, 90, 5, 0, 0, 90, 10, 0, 0, 0, 0, 0]
    path = tmp_path / "dataset-x_walk.bvh"
    path.write_text(_bvh(BANDAI_STYLE, [f0, f1]))
    clip = load_bvh(path)
    assert clip.skeleton == "bandai"
    assert clip.meta["unit_scale"] == 0.01
    assert clip.joint_names == ["Hips", "Spine"]  # dummy root dropped
    assert clip.parents.tolist() == [-1, 0]
    np.testing.assert_allclose(clip.positions[0], [[0.1, 0.9, 0.05], [0.2, 0.9, 0.05]], atol=1e-12)
    np.testing.assert_allclose(clip.positions[1], [[0.1, 0.9, 1.05], [0.1, 0.9, 0.95]], atol=1e-12)
    assert clip.fps == 30.0
    # local transforms of the new root reproduce the positions
    _, pos = forward_kinematics(clip.parents, clip.local_rotations,
                                clip.meta["local_translations"])
    np.testing.assert_allclose(pos, clip.positions, atol=1e-12)
    full = load_bvh(path, drop_static_root=False)
    assert full.num_joints == 3
    np.testing.assert_allclose(full.positions[:, 1:], clip.positions, atol=1e-12)


def test_bvh_unit_auto_detection(tmp_path):
    text = _bvh("""ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT head
  {
    OFFSET 0 80 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
  JOINT foot
  {
    OFFSET 0 -90 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}""", [[0, 90, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]])
    path = tmp_path / "generic.bvh"
    path.write_text(text)
    clip = load_bvh(path)
    assert clip.skeleton == "bvh-generic"
    assert clip.meta["unit_scale"] == 0.01 and clip.meta["unit_scale_from"] == "auto"
    np.testing.assert_allclose(clip.positions[0, :, 1], [0.9, 1.7, 0.0], atol=1e-12)
    cmu = load_bvh(path, skeleton="cmu")
    assert cmu.meta["unit_scale"] == pytest.approx(CMU_UNIT_TO_M)
    assert CMU_UNIT_TO_M == pytest.approx(0.056444, abs=1e-6)


def _random_rotations(rng, shape):
    from scipy.spatial.transform import Rotation
    n = int(np.prod(shape))
    return Rotation.random(n, random_state=rng).as_matrix().reshape(*shape, 3, 3)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX"])
def test_bvh_write_read_round_trip(tmp_path, order):
    rng = np.random.default_rng(1)
    names = ["root", "spine", "head", "arm", "hand", "leg"]
    parents = np.array([-1, 0, 1, 1, 3, 0])  # depth-first order
    offsets = rng.normal(size=(6, 3)) * 20
    offsets[0] = 0
    t = 7
    rots = _random_rotations(rng, (t, 6))
    root = rng.normal(size=(t, 3)) * 50
    trans = np.broadcast_to(offsets, (t, 6, 3)).copy()
    trans[:, 0] = root
    _, expected = forward_kinematics(parents, rots, trans)
    path = tmp_path / "rt.bvh"
    write_bvh(path, names, parents, offsets, root, rots, fps=60, order=order)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    clip = load_bvh(path, unit_scale=1.0)
    assert clip.joint_names == names and clip.parents.tolist() == parents.tolist()
    assert clip.fps == 60.0
    np.testing.assert_allclose(clip.positions, expected, atol=1e-6 * 50)
    np.testing.assert_allclose(clip.local_rotations, rots, atol=1e-6)


def test_bvh_bad_input_names_file(tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n}\n"
                    "MOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n")
    with pytest.raises(ValueError, match="bad.bvh.*header says 2 frames"):
        load_bvh(path)


# ---------------------------------------------------------------- ASF/AMC

ASF = """# tiny test skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle deg
:documentation
  synthetic
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 0 1 0
     length 10
     axis 0 0 0  XYZ
    dof rx ry rz
    limits (-180.0 180.0)
           (-180.0 180.0)
           (-180.0 180.0)
  end
  begin
     id 2
     name b
     direction 1 0 0
     length 5
     axis 0 0 90  XYZ
    dof rx
    limits (-180.0 180.0)
  end
:hierarchy
  begin
    root a
    a b
  end
"""

AMC = """#!OML:ASF test.asf
:FULLY-SPECIFIED
:DEGREES
1
root 0 0 0 0 0 0
a 0 0 90
b 90
2
root 1 2 3 0 0 0
a 0 0 0
b 0
"""


def test_asf_amc_hand_computed(tmp_path):
    (tmp_path / "test.asf").write_text(ASF)
    (tmp_path / "test_01.amc").write_text(AMC)
    clip = load_asf_amc(tmp_path / "test.asf", tmp_path / "test_01.amc")
    s = 0.0254 / 0.45
    assert clip.joint_names == ["root", "a", "b"] and clip.parents.tolist() == [-1, 0, 1]
    # frame 1: a = Rz(90); tip a = 10 * Rz(90) @ +y = (-10, 0, 0).
    # b: C = Rz(90), M = Rx(90) -> L = C M C^-1 = Ry(90); G_b = Rz(90) Ry(90);
    # G_b @ +x = Rz(90) @ (0, 0, -1) = (0, 0, -1) -> tip b = (-10, 0, -5).
    np.testing.assert_allclose(clip.positions[0], np.array([[0, 0, 0], [-10, 0, 0], [-10, 0, -5]]) * s,
                               atol=1e-12)
    np.testing.assert_allclose(clip.positions[1], np.array([[1, 2, 3], [1, 12, 3], [6, 12, 3]]) * s,
                               atol=1e-12)
    assert clip.skeleton == "cmu_asf" and clip.fps == 120.0
    assert s == pytest.approx(CMU_UNIT_TO_M)
    # discovery pairs the AMC with its ASF
    assert load_clip(tmp_path / "test_01.amc").positions.shape == (2, 3, 3)


def test_amc_bad_values(tmp_path):
    (tmp_path / "t.asf").write_text(ASF)
    (tmp_path / "t.amc").write_text(":DEGREES\n1\nroot 0 0 0 0 0 0\na 0 0\nb 0\n")
    with pytest.raises(ValueError, match="t.amc.*bone 'a'"):
        load_asf_amc(tmp_path / "t.asf", tmp_path / "t.amc")


# ---------------------------------------------------------------- DeepMimic


def _dm_frame(dt, root_pos, root_q=(1, 0, 0, 0), r_knee=0.0):
    ident = [1.0, 0.0, 0.0, 0.0]
    row = [dt, *root_pos, *root_q]
    row += ident + ident            # chest, neck
    row += ident + [r_knee] + ident  # r_hip, r_knee, r_ankle
    row += ident + [0.0]            # r_shoulder, r_elbow
    row += ident + [0.0] + ident    # l_hip, l_knee, l_ankle
    row += ident + [0.0]            # l_shoulder, l_elbow
    assert len(row) == 44
    return row


def test_deepmimic_uneven_dt_and_fk(tmp_path):
    c45 = np.sqrt(0.5)
    frames = [
        _dm_frame(0.1, [0, 0.9, 0]),
        _dm_frame(0.2, [0, 0.9, 0], r_knee=np.pi / 2),
        _dm_frame(0.1, [1, 0.9, 0], root_q=(c45, 0, c45, 0)),  # 90 deg about y
    ]
    path = tmp_path / "humanoid3d_test.txt"
    path.write_text(json.dumps({"Loop": "none", "Frames": frames}))
    clip = load_deepmimic(path)
    assert clip.num_joints == 15 and clip.skeleton == "deepmimic"
    np.testing.assert_allclose(clip.times, [0.0, 0.1, 0.3])
    assert clip.meta["uneven_dt"]
    p = clip.positions
    np.testing.assert_allclose(p[0, 2], [0, 0.9 + 0.236151 + 0.223894, 0], atol=1e-12)
    # knee about local z by +90 deg sends the shin (0,-l,0) to (+l,0,0)
    np.testing.assert_allclose(p[1, 5] - p[1, 4], [0.40987, 0, 0], atol=1e-12)
    # root yaw 90 sends the right hip offset +z to +x
    np.testing.assert_allclose(p[2, 3], [1 + 0.084887, 0.9, 0], atol=1e-12)
    np.testing.assert_allclose(DEEPMIMIC_OFFSETS[8], [0, -0.258947, 0])


def test_deepmimic_bad_rows(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text(json.dumps({"Frames": [[0.1, 1, 2]]}))
    with pytest.raises(ValueError, match="bad.txt.*'Frames'"):
        load_deepmimic(path)


# ---------------------------------------------------------------- ASE


def _write_ase(path, t=3):
    def wrap(a):
        return {"arr": np.asarray(a), "context": {"dtype": str(np.asarray(a).dtype)}}

    rot = np.zeros((t, 3, 4))
    rot[..., 3] = 1.0  # identity (x, y, z, w)
    root = np.tile([1.0, 2.0, 3.0], (t, 1))
    root[:, 0] += np.arange(t) * 0.01
    d = collections.OrderedDict(
        rotation=wrap(rot),
        root_translation=wrap(root),
        skeleton_tree={"node_names": ["pelvis", "torso", "sword"],
                       "parent_indices": wrap(np.array([-1, 0, 1])),
                       "local_translation": wrap(np.array([[0, 0, 0], [0, 0, 0.2], [0.1, 0, 0]],
                                                          dtype=np.float32))},
        is_local=True,
        fps=np.array(30),
        __name__="SkeletonMotion",
    )
    np.save(path, np.array(d, dtype=object), allow_pickle=True)


def test_ase_zup_to_yup_and_props(tmp_path):
    path = tmp_path / "motion.npy"
    _write_ase(path)
    clip = load_ase(path)
    assert clip.joint_names == ["pelvis", "torso"] and clip.parents.tolist() == [-1, 0]
    assert clip.fps == 30.0 and clip.skeleton == "ase"
    # Z-up (x, y, z) -> Y-up (x, z, -y)
    np.testing.assert_allclose(clip.positions[0], [[1, 3, -2], [1, 3.2, -2]], atol=1e-6)
    assert clip.meta["dropped"] == ["sword"]


def test_ase_refuses_unsafe_payload(tmp_path):
    from htd_refine.core.safe_pickle import UnsafePickleError

    class Evil:
        def __reduce__(self):
            return (os.system, ("echo hi",))

    path = tmp_path / "evil.npy"
    np.save(path, np.array({"rotation": Evil()}, dtype=object), allow_pickle=True)
    with pytest.raises(UnsafePickleError, match="evil.npy"):
        load_ase(path)


# ---------------------------------------------------------------- resample / glitch


def _line_clip(t=90, fps=30.0, speed=1.0, times=None):
    tt = np.arange(t) / fps if times is None else times
    pos = np.zeros((t, 2, 3))
    pos[:, 0, 0] = speed * tt
    pos[:, 1, 0] = speed * tt
    pos[:, 1, 1] = 1.0
    return MocapClip("line", ["a", "b"], np.array([-1, 0]), pos, fps, "mem", "bvh-generic",
                     times=times)


def test_resample_uniform_and_uneven():
    clip = _line_clip(t=121, fps=120.0)
    out = resample_clip(clip, 30)
    assert out.fps == 30 and out.num_frames == 31 and out.times is None
    np.testing.assert_allclose(out.positions[:, 0, 0], np.arange(31) / 30, atol=1e-12)
    times = np.array([0.0, 0.05, 0.3, 0.35, 0.5])
    uneven = _line_clip(t=5, fps=20.0, times=times)
    out = resample_clip(uneven, 10)
    assert out.num_frames == 6
    np.testing.assert_allclose(out.positions[:, 0, 0], np.arange(6) / 10, atol=1e-12)


def test_glitch_spike_interpolated():
    clip = _line_clip()
    bad = clip.positions.copy()
    bad[20, 1] += [0.0, 1.0, 0.0]      # 1-frame spike: 30 m/s
    bad[50:53, 0] += [0.8, 0.0, 0.0]   # 3-frame displaced block
    out, rep = clean_glitches(clip.replace(positions=bad))
    assert len(out) == 1 and out[0].num_frames == 90
    np.testing.assert_allclose(out[0].positions, clip.positions, atol=1e-12)
    assert rep.interpolated == [(20, 21), (50, 53)] and not rep.removed


def test_glitch_long_split_and_teleport():
    clip = _line_clip(t=120)
    bad = clip.positions.copy()
    # 8 frames of jitter (every step too fast): too long to interpolate
    bad[40:48, 1] += np.array([[0.0, 2.0 * (-1) ** k, 0.0] for k in range(8)])
    bad[90:] += [5.0, 0.0, 0.0]       # teleport, 150 m/s
    out, rep = clean_glitches(clip.replace(positions=bad))
    assert rep.removed == [(40, 48)] and rep.cuts == [90]
    assert [c.meta["glitch_segment"] for c in out] == [(0, 40), (48, 90), (90, 120)]
    # a long displaced block (fast in, slow inside, fast out) is cut at both
    # ends; the 8-frame block is shorter than min_segment_frames and dropped
    blk = clip.positions.copy()
    blk[40:48, 1] += [0.0, 2.0, 0.0]
    out, rep = clean_glitches(clip.replace(positions=blk))
    assert rep.cuts == [40, 48] and rep.dropped_segments == [(40, 48)]
    assert [c.meta["glitch_segment"] for c in out] == [(0, 40), (48, 120)]
    assert all(np.all(np.linalg.norm(np.diff(c.positions, axis=0), axis=-1) * 30 < 12) for c in out)
    # a lone fast step below 2x the limit is kept
    fast = clip.positions.copy()
    fast[60:] += [0.5, 0, 0]  # 15 m/s once
    out, rep = clean_glitches(clip.replace(positions=fast))
    assert len(out) == 1 and rep.fast_steps == [59]


# ---------------------------------------------------------------- discovery


def test_find_clips_and_pool(tmp_path):
    (tmp_path / "bvh").mkdir()
    (tmp_path / "bvh" / "dataset-1_x.bvh").write_text(
        _bvh(BANDAI_STYLE, [[0, 0, 0, 0, 0, 0, 10 + k, 90, 5, 0, 0, 0, 10, 0, 0, 0, 0, 0]
                            for k in range(40)]))
    (tmp_path / "cmu").mkdir()
    (tmp_path / "cmu" / "test.asf").write_text(ASF)
    amc = ":DEGREES\n" + "".join(f"{k + 1}\nroot 0 30 0 0 0 0\na 0 0 0\nb 0\n" for k in range(48))
    (tmp_path / "cmu" / "test_01.amc").write_text(amc)
    (tmp_path / "dm").mkdir()
    (tmp_path / "dm" / "walk.txt").write_text(json.dumps(
        {"Frames": [_dm_frame(1 / 60, [k / 60, 0.9, 0]) for k in range(60)]}))
    (tmp_path / "dm" / "character.txt").write_text(json.dumps({"Skeleton": {}}))
    (tmp_path / "dm" / "notes.txt").write_text("hello")
    _write_ase(tmp_path / "m.npy", t=40)
    np.save(tmp_path / "plain.npy", np.zeros(3))
    found = [p.relative_to(tmp_path).as_posix() for p in find_clips(tmp_path)]
    assert found == ["bvh/dataset-1_x.bvh", "cmu/test_01.amc", "dm/walk.txt", "m.npy"]
    reports = []
    pool = load_pool(tmp_path, fps=30, progress=False, reports=reports)
    assert [c.skeleton for c in pool] == ["bandai", "cmu_asf", "deepmimic", "ase"]
    assert all(c.fps == 30 and c.times is None for c in pool)
    assert [c.num_frames for c in pool] == [40, 12, 30, 40]
    assert len(reports) == 4
    assert len(load_pool(tmp_path, max_clips=2, progress=False)) == 2


# ---------------------------------------------------------------- real data (optional)

DATA = data_dir()
MOCAP = DATA / "mocap"


REAL_SMOKE = [
    ("bandai_namco_1/data/dataset-1_walk_normal_001.bvh", "Head", "Foot_L"),
    ("cmu_131_bvh/131_01.bvh", "Head", "LeftAnkle"),
    ("deepmimic/motions/humanoid3d_walk.txt", "neck", "left_ankle"),
    ("ase/motions/amp_humanoid_walk.npy", "head", "left_foot"),
]


@pytest.mark.skipif(not MOCAP.is_dir(), reason=f"needs the real mocap folder {MOCAP} "
                    "(docs/data.md; set HTD_REFINE_DATA)")
def test_real_data_smoke():
    """One real clip of each format: y-up metres, feet near the floor (every case found is checked)."""
    bad, seen = [], 0
    for rel, head, foot in REAL_SMOKE:
        path = MOCAP / rel
        if not path.exists():
            continue
        seen += 1
        clip = resample_clip(load_clip(path), 30)
        p = clip.positions
        h = np.median(p[:, clip.joint_index(head), 1] - p[:, clip.joint_index(foot), 1])
        if not (1.0 < h < 1.9 and np.percentile(p[..., 1].min(axis=1), 50) < 0.2 and np.isfinite(p).all()):
            bad.append((rel, float(h)))
    if not seen:
        from tests.helpers.data_skips import needs

        pytest.skip(needs(*[f"mocap/{r}" for r, _, _ in REAL_SMOKE], what="one real clip of each format (any of)"))
    assert not bad, bad
