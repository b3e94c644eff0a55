"""The result guard (optim/guard.py) and the robust start (optim/robust_start.py), issue 25.

* a good input passes as "ok" and the guard changes nothing;
* a deliberately impossible input (keypoints of another person, cues from another clip) ends as a
  marked fallback to the input, bit for bit, in ``refine()``, ``refine`` (npz field, warning line,
  report), ``batch`` (manifest), ``--stream`` and ``--track all``;
* a short clip whose init sits 1.2 m from its keypoints in camera space (the issue's failing start) is
  brought onto them by the robust start and ends better than the unguarded code.
"""
import json

import numpy as np
import pytest

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.cli import main
from htd_refine.optim import RefineConfig, refine
from htd_refine.optim.guard import compare, figures
from tests.helpers.walks import exact_cues, make_walk, per_joint_error, world_coco


@pytest.fixture(scope="module")
def body():
    return SkeletonBody("smpl")


def _impossible_cues(body, seq):
    """Keypoints of another person (arms raised, mirrored in the image, 300 px aside) and velocities of another clip."""
    T = seq.num_frames
    walker = make_walk(T, seed=3)
    bp = np.asarray(walker.body_pose, np.float64).reshape(T, -1, 3).copy()
    bp[:, 15, 2], bp[:, 16, 2] = 1.2, -1.2  # arms up instead of down
    other = exact_cues(body, walker.replace(body_pose=bp.reshape(T, -1).astype(np.float32)))
    kp = np.asarray(other.kp2d).copy()
    kp[..., 0] = 2 * float(seq.K[0, 0, 2]) - kp[..., 0] + 300.0
    return other.replace(kp2d=kp, vel=np.asarray(other.vel)[::-1].copy(), acc=np.asarray(other.acc)[::-1].copy())


def test_good_input_passes_and_guard_changes_nothing(body):
    noisy = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, make_walk(60))
    on = refine(noisy, body, cues, RefineConfig(progress=False))
    off = refine(noisy, body, cues, RefineConfig(progress=False, guard=False))
    assert on.guard["status"] == "ok" and not on.guard["attempts"][0]["failed"]
    np.testing.assert_array_equal(on.sequence.transl, off.sequence.transl)
    np.testing.assert_array_equal(on.sequence.body_pose, off.sequence.body_pose)
    assert on.report()["guard"]["status"] == "ok"
    assert not on.start["applied"]  # the start was within the gate: left as it was


def test_impossible_input_is_a_marked_fallback_to_the_input(body):
    seq = make_walk(90, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    res = refine(seq, body, _impossible_cues(body, seq), RefineConfig(progress=False))
    assert res.guard["status"] == "fallback_init", res.guard
    assert [a["attempt"] for a in res.guard["attempts"]] == ["default", "robust"]
    assert all(a["failed"] for a in res.guard["attempts"])
    for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c"):
        np.testing.assert_array_equal(getattr(res.sequence, k), getattr(seq, k))
    assert "input is returned unchanged" in res.guard["reason"]


def test_compare_flags_each_check():
    before = {
        "finite": True,
        "reprojection_px_median": 10.0,
        "reprojection_px_mean": 12.0,
        "velocity_residual_mps": 0.3,
        "jitter": 50.0,
        "root_travel_m": 2.0,
    }
    assert compare(before, dict(before)) == []
    assert compare(before, {"finite": False}) == ["non-finite values"]
    assert any("reprojection" in f for f in compare(before, {**before, "reprojection_px_mean": 12.5}))
    assert compare(before, {**before, "velocity_residual_mps": 0.4}) == []  # within 25 % + 0.05 m/s
    assert any("velocity" in f for f in compare(before, {**before, "velocity_residual_mps": 0.5}))
    assert any("jitter" in f for f in compare(before, {**before, "jitter": 5200.0}))
    assert any("travel" in f for f in compare(before, {**before, "root_travel_m": 30.0}))
    assert compare(before, {**before, "root_travel_m": 4.0}, scale=2.0) == []  # an applied ×2 layout scale


def _offset(seq, delta):
    from htd_refine.bench.stress import camera_space_offset

    return camera_space_offset(seq, np.asarray(delta, np.float64))


def test_robust_start_brings_a_far_init_onto_its_keypoints(body):
    """35 frames, init 1.0 m from its keypoints in camera space (mostly across the image): aligned, refined close
    to the truth."""
    clean = make_walk(35)
    cues = exact_cues(body, clean)
    far = _offset(make_walk(35, pose_noise=0.02, root_noise=0.01, orient_noise=0.01), [0.7, -0.6, -0.3])
    before = figures(far, body, cues)
    res = refine(far, body, cues, RefineConfig(progress=False))
    assert res.start["applied"] and res.start["misfit_rel"] > 0.1, res.start
    assert res.start["misfit_px_after"] < 0.3 * res.start["misfit_px"]
    assert res.start["gm_rounds"] and res.guard["status"] == "ok"
    after = figures(res.sequence, body, cues)
    assert after["reprojection_px_median"] < 0.05 * before["reprojection_px_median"]
    e_init = per_joint_error(world_coco(body, far), world_coco(body, clean))
    e_ref = per_joint_error(world_coco(body, res.sequence), world_coco(body, clean))
    assert e_ref < 0.25 * e_init, (e_init, e_ref)


def test_robust_start_off_and_within_gate_leave_the_sequence():
    from htd_refine.optim.robust_start import align_to_keypoints

    body = SkeletonBody("smpl")
    seq = make_walk(30)
    cues = exact_cues(body, seq)
    out, info = align_to_keypoints(seq, world_coco(body, seq), cues)
    assert out is seq and not info["applied"] and info["misfit_rel"] < 0.01


# ---------------------------------------------------------------------------------------
# the command line: refine, --stream, batch, --track all
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def impossible_files(tmp_path_factory, body):
    from htd_refine.cues.cues import save_cues_npz
    from htd_refine.io.npz import save_sequence_npz

    d = tmp_path_factory.mktemp("impossible")
    seq = make_walk(90, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = _impossible_cues(body, seq)
    seq = seq.replace(kp2d=np.asarray(cues.kp2d, np.float32), kp2d_conf=np.ones((90, 17), np.float32))
    save_sequence_npz(d / "in.npz", seq)
    save_cues_npz(d / "cues.npz", cues)
    return d


@pytest.mark.parametrize("extra", [[], ["--stream"]], ids=["offline", "stream"])
def test_cli_refine_marks_a_fallback(impossible_files, tmp_path, capsys, extra):
    d = impossible_files
    out, rep = tmp_path / "out.npz", tmp_path / "rep.json"
    rc = main(["refine", str(d / "in.npz"), "-o", str(out), "--cues", str(d / "cues.npz"), "--report", str(rep),
               "--quiet", "--body", "skeleton"] + extra)
    assert rc == 0  # documented: the exit code stays 0, one warning line says what was written
    err = capsys.readouterr().err
    assert "warning:" in err and "fell back to the input" in err and "fallback_init" in err
    with np.load(out) as z:
        assert str(z["guard_status"]) == "fallback_init"
        with np.load(d / "in.npz") as zi:
            np.testing.assert_array_equal(z["transl"], zi["transl"])
    assert json.loads(rep.read_text())["guard"]["status"] == "fallback_init"


def test_batch_manifest_carries_the_guard_status(impossible_files, tmp_path):
    d = impossible_files
    out = tmp_path / "batch"
    assert main(["batch", str(d / "in.npz"), "-o", str(out), "--cues", str(d / "cues.npz"), "--quiet"]) == 0
    rows = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines() if line.strip()]
    row = [r for r in rows if r.get("input", "").endswith("in.npz")][-1]
    assert row["status"] == "ok" and row["refine_status"] == "fallback_init", row


def test_track_all_marks_each_person(body, tmp_path, capsys):
    """--track all: every person judged on its own; the impossible one falls back, the good one does not."""
    from htd_refine.optim.multi import refine_people

    good = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    bad = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02, seed=5)
    good.meta.update(track=0, frames=np.arange(60))
    bad.meta.update(track=1, frames=np.arange(60))
    res = refine_people([good, bad], body, [exact_cues(body, make_walk(60)), _impossible_cues(body, bad)],
                        RefineConfig(progress=False))
    st = [r.guard["status"] for r in res.people]
    assert st == ["ok", "fallback_init"], st
    assert [p["guard"]["status"] for p in res.report()["people"]] == st
