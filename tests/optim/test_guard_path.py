"""optim/guard_path: a refined root path that left the input's where the planted feet do not back the move."""
import math

import numpy as np
import pytest

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim import RefineConfig, refine
from htd_refine.optim.guard import _mark_path_move, warning_line
from htd_refine.optim.guard_path import PATH_MOVE_PCT, on_input_path, path_move_check
from tests.helpers.walks import exact_cues, make_walk


@pytest.fixture(scope="module")
def body():
    return SkeletonBody("smpl")


def _stand(T=60, fps=30.0, wobble_m=0.0, speed_mps=0.3):
    """A body in its rest pose gliding forward at ``speed_mps`` (every foot point level, so all are planted and slide
    at that speed), with a lateral wobble of ``wobble_m`` at 1 Hz on top (the feet slide faster)."""
    seq = make_walk(T, fps)
    t = np.arange(T) / fps
    transl = np.stack((wobble_m * np.sin(2 * math.pi * t), np.full(T, 0.9), speed_mps * t), -1)
    zeros = np.zeros_like(np.asarray(seq.body_pose))
    return seq.replace(body_pose=zeros, global_orient=np.zeros_like(np.asarray(seq.global_orient)),
                       transl=transl.astype(np.float32))


def test_on_input_path_keeps_the_refined_body_and_the_input_path_shape():
    a, b = _stand(), _stand(wobble_m=0.2)
    b = b.replace(transl=(np.asarray(b.transl) + [0.5, 0.0, -1.0]).astype(np.float32))
    out = on_input_path(a, b)
    d = np.asarray(out.transl, np.float64) - np.asarray(a.transl, np.float64)
    np.testing.assert_allclose(d, np.broadcast_to(d.mean(0), d.shape), atol=1e-5)  # the input's shape, shifted
    np.testing.assert_allclose(d.mean(0), (np.asarray(b.transl, np.float64) - np.asarray(a.transl)).mean(0),
                               atol=1e-5)
    assert np.array_equal(out.body_pose, b.body_pose) and np.array_equal(out.global_orient, b.global_orient)


def test_a_move_the_feet_do_not_back_is_flagged_and_one_they_back_is_not(body):
    straight, wobbly = _stand(), _stand(wobble_m=0.15)
    why, info = path_move_check(body, straight, wobbly)  # the refinement added a wobble the feet slide with
    assert info["path_from_input_pct"] > PATH_MOVE_PCT
    assert info["feet_speed_on_input_path_mps"] < 0.9 * info["feet_speed_refined_mps"]
    assert why is not None and why.startswith("path_check:") and "do not back" in why
    why, info = path_move_check(body, wobbly, straight)  # it removed one: the feet back the move
    assert why is None and info["feet_speed_on_input_path_mps"] > info["feet_speed_refined_mps"]
    why, info = path_move_check(body, straight, straight)  # no move: the slides are not even looked at
    assert why is None and info["path_from_input_pct"] < 1e-6 and "feet_speed_refined_mps" not in info
    why, info = path_move_check(body, straight, _stand(wobble_m=0.002))  # a move within PATH_MOVE_PCT: not judged
    assert why is None and 0.0 < info["path_from_input_pct"] < PATH_MOVE_PCT and "feet_speed_refined_mps" not in info


def test_the_guard_marks_a_short_clip_written_as_refined_and_never_looks_at_a_long_one(body, monkeypatch):
    import htd_refine.optim.guard_path as guard_path

    noisy = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, make_walk(60))
    plain = refine(noisy, body, cues, RefineConfig(progress=False))
    assert plain.guard["status"] == "ok" and "path_from_input_pct" in plain.guard["path_check"]
    flagged = ("path_check: test", {"path_from_input_pct": 9.0})
    monkeypatch.setattr(guard_path, "path_move_check", lambda *a, **k: flagged)
    marked = refine(noisy, body, cues, RefineConfig(progress=False))
    assert marked.guard["status"] == "uncertain" and marked.guard["reason"] == "path_check: test"
    assert marked.report()["guard"]["status"] == "uncertain"
    for k in ("global_orient", "body_pose", "transl"):
        np.testing.assert_array_equal(getattr(marked.sequence, k), getattr(plain.sequence, k))
    assert "could not judge" in warning_line(marked.guard, "clip.npz")
    # 4 s or more (where no post-solve check runs), a static camera, or a run already marked: not looked at
    T = noisy.num_frames
    static = noisy.replace(R_w2c=np.repeat(np.asarray(noisy.R_w2c)[:1], T, 0),
                           t_w2c=np.repeat(np.asarray(noisy.t_w2c)[:1], T, 0))
    for seq, guard in ((make_walk(120), {"status": "ok"}), (static, {"status": "ok"}),
                       (noisy, {"status": "uncertain", "reason": "two runs"})):
        _mark_path_move(guard, body, seq, plain)
        assert "path_check" not in guard and guard.get("reason") != "path_check: test"
