"""optim/guard_uncertain: the post-solve checks' two runs, how far apart they are, and the "uncertain" mark."""
import numpy as np
import pytest

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim import RefineConfig, refine
from htd_refine.optim.guard import warning_line
from htd_refine.optim.guard_uncertain import (
    NEARER_PATH_PCT,
    UNCERTAIN_PATH_PCT,
    UNCERTAIN_SLIDE_MARGIN,
    path_disagreement_pct,
    uncertain_reason,
)
from tests.helpers.walks import exact_cues, make_walk


@pytest.fixture(scope="module")
def body():
    return SkeletonBody("smpl")


def test_a_moved_copy_agrees_and_a_rescaled_path_does_not(body):
    seq = make_walk(60)
    t = np.asarray(seq.transl, np.float64)
    moved = seq.replace(transl=(t + [0.7, 0.0, -1.5]).astype(np.float32))
    assert path_disagreement_pct(body, seq, seq) == pytest.approx(0.0, abs=1e-9)
    assert path_disagreement_pct(body, seq, moved) < 1e-3  # rigidly aligned, as RTE aligns
    grown = seq.replace(transl=(t[0] + 1.3 * (t - t[0])).astype(np.float32))
    p = path_disagreement_pct(body, seq, grown)
    assert p > UNCERTAIN_PATH_PCT  # a path 30 % longer: as a wrong layout scale of x1.3 makes it
    assert path_disagreement_pct(body, seq, seq.replace(transl=(t[0] + 1.02 * (t - t[0])).astype(np.float32))) < p / 5


def _info(p, kept_speed, other_speed, kept=True, check="scale_check"):
    keys = {"scale_check": ("feet_speed_scaled_mps", "feet_speed_unscaled_mps"),
            "declined_check": ("feet_speed_default_mps", "feet_speed_uncalibrated_mps")}[check]
    first, alt = (kept_speed, other_speed) if kept else (other_speed, kept_speed)
    return {check: {"path_disagreement_pct": p, keys[0]: first, keys[1]: alt, "kept": kept}}


def test_uncertain_where_the_runs_disagree_and_the_feet_barely_choose():
    near = 1.0 + 0.5 * UNCERTAIN_SLIDE_MARGIN
    far = 1.0 + 2.0 * UNCERTAIN_SLIDE_MARGIN
    big = 2.0 * UNCERTAIN_PATH_PCT
    assert uncertain_reason({}) is None and uncertain_reason({"scale_check": None}) is None
    assert uncertain_reason(_info(big, 0.30, 0.30 * near)) is not None
    assert uncertain_reason(_info(big, 0.30, 0.30 * near, check="declined_check")).startswith("declined_check")
    assert uncertain_reason(_info(big, 0.30, 0.30 * far)) is None  # the feet chose clearly
    assert uncertain_reason(_info(big, 0.30, 0.30 / far)) is None  # either way (a check's margin is wider)
    assert uncertain_reason(_info(big, 0.30, 0.30 / near)) is not None
    # gap=True (the default's UNCERTAIN_GAP since round 10): also where the other run's feet slide slower by more,
    # not by the check's margin
    assert uncertain_reason(_info(big, 0.30, 0.30 / far), gap=True) is not None
    assert uncertain_reason(_info(big, 0.30, 0.30 * far), gap=True) is None  # the kept run's feet clearly stiller
    assert uncertain_reason(_info(0.5 * UNCERTAIN_PATH_PCT, 0.30, 0.30 / far), gap=True) is None
    assert uncertain_reason(_info(0.5 * UNCERTAIN_PATH_PCT, 0.30, 0.30 * near)) is None  # the choice hardly matters
    # the check switched: the kept run is the alternative, judged the same way
    assert uncertain_reason(_info(big, 0.20, 0.20 * near, kept=False)) is not None
    assert uncertain_reason(_info(big, 0.20, 0.20 * far, kept=False)) is None
    assert uncertain_reason(_info(big, 0.20, 0.20 / far, kept=False)) is None
    assert uncertain_reason(_info(big, 0.20, 0.20 / far, kept=False), gap=True) is not None
    assert uncertain_reason(_info(float("nan"), 0.3, 0.3)) is None  # nothing to judge by
    assert uncertain_reason({"scale_check": {"scale": 1.2, "kept": True, "skipped": "agreed"}}) is None


def test_an_uncertain_run_is_marked_and_written_as_refined(body, monkeypatch):
    import htd_refine.optim.guard as guard

    noisy = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, make_walk(60))
    plain = refine(noisy, body, cues, RefineConfig(progress=False))
    assert plain.guard["status"] == "ok" and warning_line(plain.guard) is None
    info = _info(2.0 * UNCERTAIN_PATH_PCT, 0.30, 0.31)
    monkeypatch.setattr(guard, "check_scale", lambda *a, **k: (a[4], info["scale_check"]))
    marked = refine(noisy, body, cues, RefineConfig(progress=False))
    assert marked.guard["status"] == "uncertain" and "does not show" in marked.guard["reason"]
    assert marked.report()["guard"]["status"] == "uncertain"
    for k in ("global_orient", "body_pose", "transl"):
        np.testing.assert_array_equal(getattr(marked.sequence, k), getattr(plain.sequence, k))
    line = warning_line(marked.guard, "clip.npz")
    assert line.startswith("warning: clip.npz:") and "could not judge" in line and "written as refined" in line
    # the gap between the checks: the other run's feet slid 20 % slower (the check drops a run only at 25 %)
    gap = _info(2.0 * UNCERTAIN_PATH_PCT, 0.30, 0.25)
    monkeypatch.setattr(guard, "check_scale", lambda *a, **k: (a[4], gap["scale_check"]))
    assert refine(noisy, body, cues, RefineConfig(progress=False)).guard["status"] == "uncertain"
    import htd_refine.optim.guard_uncertain as gu

    monkeypatch.setattr(gu, "UNCERTAIN_GAP", False)  # the ninth pass's band alone
    assert refine(noisy, body, cues, RefineConfig(progress=False)).guard["status"] == "ok"


class _Run:
    """A fake refinement: the planted feet's speed and the path distance the patched measure reads (``speeds``)."""

    def __init__(self, speed, path_pct, scale=1.0):
        from htd_refine.optim.scale_check import AGREED_METHOD

        self.speed, self.path_pct, self.scale = speed, path_pct, scale
        self.sequence = self
        self.scale_info = {"method": AGREED_METHOD} if scale != 1.0 else {"reason": "disabled"}


def _checked(scaled, alt, nearer):
    from dataclasses import replace

    from htd_refine.optim.scale_check import check_scale
    from htd_refine.optim.scale_trials import with_trials

    cfg = RefineConfig(progress=False)
    cfg = replace(cfg, scale=with_trials(cfg.scale, nearer_check=nearer))
    return check_scale(None, object(), None, cfg, scaled, lambda *a: alt, skate=True)


def test_where_the_feet_barely_choose_the_run_nearer_the_input_is_kept(speeds):
    # the unscaled run slides 7 % less (the check's margin is 25 %) and its path is nearer the input's: taken
    scaled, alt = _Run(0.30, 8.0, scale=1.2), _Run(0.28, 5.0)
    res, info = _checked(scaled, alt, nearer=True)
    assert res is alt and not info["kept"] and info["path_from_input_pct"] == [8.0, 5.0]
    assert "nearer the input's" in res.scale_info["reason"]
    res, info = _checked(scaled, alt, nearer=False)  # off: the check as before
    assert res is scaled and info["kept"] and "path_from_input_pct" not in info
    # the unscaled run slides more, or strays farther from the input, or the two hardly differ: the scale stays
    assert _checked(scaled, _Run(0.32, 5.0), nearer=True)[0] is scaled
    near = _Run(0.30, 3.0, scale=1.2)
    assert _checked(near, _Run(0.28, 5.0), nearer=True)[0] is near
    small = _Run(0.28, 0.5 * NEARER_PATH_PCT)  # the two runs' paths within NEARER_PATH_PCT
    assert _checked(_Run(0.30, 8.0, scale=1.2), small, nearer=True)[1].get("path_from_input_pct") is None
