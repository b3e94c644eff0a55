"""Several people refined together (htd_refine.optim.multi) and the multi-person output (htd_refine.io.people)."""
import numpy as np
import pytest

from htd_refine.body import pose_sequence
from htd_refine.io.people import LAYOUT, load_people, save_people_npz
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.multi import refine_people, shared_camera
from tests.helpers.multi import BODY, START_B, T, _metrics, _write_tram, two_walkers


@pytest.fixture(scope="module")
def scene_two():
    """Two walkers filmed by one static camera; B enters at frame 20. Both inits share one estimated camera."""
    return two_walkers()


CFG = RefineConfig(solver=SolverConfig(iters=120), progress=False)


def test_two_people_together_no_worse_than_alone_and_one_camera(scene_two, tmp_path):
    gts, seqs, cues, _ = scene_two
    alone = [refine(s, BODY, c, CFG).sequence for s, c in zip(seqs, cues)]
    res = refine_people(seqs, BODY, cues, CFG)
    together = [r.sequence for r in res.people]
    for gt, a, b, s in zip(gts, alone, together, seqs):
        (ea, ja), (eb, jb), (_, j0) = _metrics(gt, a), _metrics(gt, b), _metrics(gt, s)
        assert eb <= 1.02 * ea + 1.0, (ea, eb)  # WA-MPJPE mm
        assert jb <= 1.02 * ja + 1e-3, (ja, jb)
        assert jb < j0  # and the refinement did something
    # one camera: at shared frames both people carry exactly the same extrinsics
    A, B = together
    np.testing.assert_array_equal(A.R_w2c[START_B:], B.R_w2c)
    np.testing.assert_array_equal(A.t_w2c[START_B:], B.t_w2c)
    assert res.camera.frames.tolist() == list(range(T))
    # written together, read back: P people, one camera
    extras = [{"joints_world": pose_sequence(BODY, s).joints.numpy()} for s in together]
    p = save_people_npz(tmp_path / "people.npz", together, res.camera.frames, res.camera.R_w2c, res.camera.t_w2c,
                        res.camera.K, extras)
    back = load_people(p)
    assert [s.meta["track"] for s in back] == [0, 1] and back[1].meta["frames"][0] == START_B
    np.testing.assert_allclose(back[1].transl, B.transl)
    np.testing.assert_allclose(back[1].R_w2c, B.R_w2c)
    assert back[0].meta["arrays"]["joints_world"].shape[0] == T
    # the top level is person 0 in the single-person layout
    from htd_refine.io.npz import load_sequence_npz

    np.testing.assert_allclose(load_sequence_npz(p).transl, A.transl)
    with np.load(p) as z:
        assert str(z["people_layout"]) == LAYOUT


def test_one_person_is_plain_refine(scene_two):
    _, seqs, cues, _ = scene_two
    cfg = RefineConfig(solver=SolverConfig(iters=30), progress=False)
    a = refine(seqs[0], BODY, cues[0], cfg)
    b = refine_people([seqs[0]], BODY, [cues[0]], cfg).people[0]
    assert abs(a.scale - b.scale) < 1e-9
    np.testing.assert_allclose(b.sequence.transl, a.sequence.transl, atol=1e-5)
    np.testing.assert_allclose(b.sequence.t_w2c, a.sequence.t_w2c, atol=1e-5)


def test_cameras_recovered_per_track_are_averaged(scene_two):
    from htd_refine.optim.camera import FROM_ROOTS

    _, (sA, sB), _, _ = scene_two
    rng = np.random.default_rng(0)
    sB2 = sB.replace(t_w2c=sB.t_w2c + rng.normal(0, 0.01, sB.t_w2c.shape).astype(np.float32),
                     meta={**sB.meta, "camera": FROM_ROOTS})
    sA2 = sA.replace(meta={**sA.meta, "camera": FROM_ROOTS})
    cam = shared_camera([sA2, sB2])
    CA = -np.einsum("tji,tj->ti", sA.R_w2c.astype(np.float64), sA.t_w2c.astype(np.float64))
    CB = -np.einsum("tji,tj->ti", sB2.R_w2c.astype(np.float64), sB2.t_w2c.astype(np.float64))
    np.testing.assert_allclose(cam.centres[:START_B], CA[:START_B], atol=1e-5)
    np.testing.assert_allclose(cam.centres[START_B:], 0.5 * (CA[START_B:] + CB), atol=1e-5)


def test_single_person_file_loads_as_a_list_of_one(tmp_path, scene_two):
    from htd_refine.io.npz import save_sequence_npz

    _, (sA, _), _, _ = scene_two
    p = save_sequence_npz(tmp_path / "one.npz", sA, joints_world=np.zeros((T, 24, 3), np.float32))
    out = load_people(p)
    assert len(out) == 1 and out[0].meta["arrays"]["joints_world"].shape == (T, 24, 3)


def test_cli_track_all_writes_every_person_with_one_camera_and_export_handles_them(scene_two, tmp_path):
    from htd_refine.cli import main

    _, seqs, _, _ = scene_two
    _write_tram(tmp_path / "tram", seqs)
    out = tmp_path / "all.npz"
    assert main(["refine", str(tmp_path / "tram"), "--track", "all", "-o", str(out), "--iters", "5", "--cues", "none",
                 "--no-postproc", "--quiet", "--report", str(tmp_path / "r.json")]) == 0
    people = load_people(out)
    assert [p.meta["track"] for p in people] == [0, 1]
    assert people[1].meta["frames"].tolist() == list(range(START_B, T))
    np.testing.assert_array_equal(people[0].R_w2c[START_B:], people[1].R_w2c)
    np.testing.assert_array_equal(people[0].t_w2c[START_B:], people[1].t_w2c)
    import json

    rep = json.loads((tmp_path / "r.json").read_text())
    assert len(rep["people"]) == 2 and rep["layout"] == LAYOUT
    # export: one file per person
    assert main(["export", str(out), "-o", str(tmp_path / "x.bvh")]) == 0
    assert (tmp_path / "x_track0.bvh").is_file() and (tmp_path / "x_track1.bvh").is_file()
    # a bad track id is a clean error, nothing written
    assert main(["refine", str(tmp_path / "tram"), "--track", "7", "-o", str(tmp_path / "no.npz"), "--iters", "2",
                 "--quiet"]) == 2
    assert not (tmp_path / "no.npz").exists()


@pytest.mark.parametrize("field, bad, says", [
    ("person_ids", lambda v: np.array(["a", "b"]), "person_ids"),
    ("camera_R_w2c", lambda v: 2.0 * v, "R_w2c"),
    ("person1.transl", lambda v: np.where(np.arange(v.size).reshape(v.shape) == 4, np.nan, v), "transl"),
    ("fps", lambda v: np.array(0.0), "fps"),
    ("camera_frames", lambda v: np.array([object()] * v.size, dtype=object), "camera_frames"),
])
def test_people_file_goes_through_the_validation_layer(scene_two, tmp_path, field, bad, says):
    from htd_refine.core.errors import InputError

    _, (sA, sB), _, _ = scene_two
    p = save_people_npz(tmp_path / "people.npz", [sA, sB], np.arange(T), sA.R_w2c, sA.t_w2c, sA.K)
    assert [s.num_frames for s in load_people(p)] == [T, T - START_B]  # the good file reads
    with np.load(p, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    d[field] = bad(d[field])
    q = tmp_path / "bad.npz"
    np.savez(q, **d)
    with pytest.raises(InputError, match=says) as e:
        load_people(q)
    assert "bad.npz" in str(e.value)
