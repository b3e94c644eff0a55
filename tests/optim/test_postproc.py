"""Contact lock + IK pins a sliding foot whose cue says it is stationary."""
import numpy as np
import pytest
import torch

from htd_refine.optim import RefineConfig, ScaleConfig, SolverConfig, refine
from htd_refine.optim.postproc import PostprocConfig, contact_targets, stationary_probability
from tests.helpers.postproc import A, B, posed, sliding_foot_case

LEFT_LEG_SMPL = [1, 4, 7, 10]  # left hip, knee, ankle, foot
LEFT_LEG_COCO = [11, 13, 15]


def test_stationary_probability_and_lock():
    p = stationary_probability(torch.tensor([0.0, 0.05, 0.1, 0.3]))
    assert torch.allclose(p, torch.tensor([1.0, 0.5, 0.0, 0.0]))
    pts = np.arange(6, dtype=float)[:, None, None] * np.ones((1, 1, 3))
    pr = np.array([0, 1, 1, 1, 0, 0], float)[:, None]
    tg = contact_targets(pts, pr)
    np.testing.assert_allclose(tg[:, 0, 0], [0, 0, 0, 0, 4, 5])  # held where the contact began


def test_sliding_foot_is_pinned():
    body, seq, cues = sliding_foot_case()
    # the paper's rule (the cue alone) and the IK's smoothness weight before issue 10's lock change
    # (w_smooth 1e2): how tightly the IK can pin a slide that starts and stops abruptly
    cfg = RefineConfig(solver=SolverConfig(iters=0), postproc=True, scale=ScaleConfig(calibration=False),
                       progress=False,  # cue contacts only
                       postproc_config=PostprocConfig(speed_source="cues", w_smooth=1e2, ground=None))
    res = refine(seq, body, cues, cfg)
    j0, c0 = posed(body, seq)
    j1, c1 = posed(body, res.sequence)
    before = np.linalg.norm(c0[B - 1, 15] - c0[A, 15])
    after = np.linalg.norm(c1[B - 1, 15] - c1[A, 15])
    assert before > 0.05
    assert after < 0.2 * before, (before, after)
    others_smpl = [j for j in range(24) if j not in LEFT_LEG_SMPL]
    others_coco = [j for j in range(17) if j not in LEFT_LEG_COCO]
    assert np.linalg.norm(j1[:, others_smpl] - j0[:, others_smpl], axis=-1).max() < 0.01
    assert np.linalg.norm(c1[:, others_coco] - c0[:, others_coco], axis=-1).max() < 0.01
    st = res.contact
    assert st["contact_frames"][0] >= B - A - 2 and st["sliding_after_m"][0] < 0.2 * st["sliding_before_m"][0]


def test_no_velocity_cues_use_own_speeds():
    body, seq, _ = sliding_foot_case()
    res = refine(seq, body, None, RefineConfig(solver=SolverConfig(iters=0), postproc=True, progress=False))
    assert res.contact["speed_source"] == "refined motion"
    # a 3.6 cm/s slide is below ξ_v: partly stationary, so the lock slows it
    assert res.contact["sliding_after_m"][0] < res.contact["sliding_before_m"][0]


def test_cues_plus_motion_locks_a_slow_point_the_cue_calls_moving():
    # Outside [A, B) the cue says the left ankle moves at 0.3 m/s, but the motion itself slides
    # at ~0.04 m/s (< ξ_v): the default "cues+motion" treats it as planted over the whole clip.
    body, seq, cues = sliding_foot_case()
    base = dict(solver=SolverConfig(iters=0), postproc=True, scale=ScaleConfig(calibration=False), progress=False)
    # the speed rule alone (ground=None: no contacts from the ground, issue 21, which would add the rest)
    only_cue = refine(
        seq, body, cues, RefineConfig(**base, postproc_config=PostprocConfig(speed_source="cues", ground=None))
    ).contact
    both = refine(seq, body, cues, RefineConfig(**base, postproc_config=PostprocConfig(ground=None))).contact
    assert both["speed_source"] == "cues+motion"
    assert only_cue["contact_frames"][0] <= B - A + 2 < both["contact_frames"][0]
    # p_s ≈ 0.6 at 0.04 m/s, so the lock is partial over a 12 cm drift: it must still reduce it.
    assert both["sliding_after_m"][0] < 0.9 * both["sliding_before_m"][0]


@pytest.mark.parametrize("optimizer", ["gn", "lbfgs"])
def test_sliding_foot_is_pinned_by_each_ik_solver(optimizer):
    """The GN IK (used with solver='lm') pins as well as L-BFGS and reaches an objective at least as low."""
    from htd_refine.optim.ik_gn import IKProblem  # noqa: F401  (the GN path's module)

    body, seq, cues = sliding_foot_case()
    cfg = RefineConfig(
        solver=SolverConfig(iters=0),
        postproc=True,
        scale=ScaleConfig(calibration=False),
        progress=False,
        postproc_config=PostprocConfig(speed_source="cues", optimizer=optimizer, w_smooth=1e2, ground=None),
    )
    res = refine(seq, body, cues, cfg)
    _, c0 = posed(body, seq)
    _, c1 = posed(body, res.sequence)
    before = np.linalg.norm(c0[B - 1, 15] - c0[A, 15])
    after = np.linalg.norm(c1[B - 1, 15] - c1[A, 15])
    assert after < 0.2 * before, (before, after)
    st = res.contact
    assert st["sliding_after_m"][0] < 0.2 * st["sliding_before_m"][0]
    if optimizer == "gn":
        assert st["ik_optimizer"] == "gn" and st["ik_iters"] <= 10
        ref = refine(
            seq,
            body,
            cues,
            RefineConfig(
                solver=SolverConfig(iters=0),
                postproc=True,
                scale=ScaleConfig(calibration=False),
                progress=False,
                postproc_config=PostprocConfig(speed_source="cues", w_smooth=1e2, optimizer="lbfgs"),
            ),
        ).contact
        w = PostprocConfig()
        obj = lambda s: w.w_contact * s["ik_contact_m2"] + w.w_keep * s["ik_keep_m2"]  # noqa: E731
        assert obj(st) <= 1.05 * obj(ref)


def test_default_smoothness_still_pins_an_abrupt_slide():
    """With the default w_smooth (1e3: smoother corrections, less jitter on the benchmark) the abrupt
    slide is pinned less tightly at its ends: measured 27 % of the slide kept (GN; 12 % at 1e2)."""
    body, seq, cues = sliding_foot_case()
    res = refine(
        seq,
        body,
        cues,
        RefineConfig(
            solver=SolverConfig(iters=0),
            postproc=True,
            scale=ScaleConfig(calibration=False),
            progress=False,
            postproc_config=PostprocConfig(speed_source="cues"),
        ),
    )
    _, c0 = posed(body, seq)
    _, c1 = posed(body, res.sequence)
    before = np.linalg.norm(c0[B - 1, 15] - c0[A, 15])
    after = np.linalg.norm(c1[B - 1, 15] - c1[A, 15])
    assert PostprocConfig().w_smooth == 1e3
    assert after < 0.35 * before, (before, after)
