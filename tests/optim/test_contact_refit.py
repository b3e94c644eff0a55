"""The contact term's ground refitted to the solved feet (issue 21, round 5, ``ContactEnergyConfig.ground_refit``)."""
from dataclasses import replace

import torch

from htd_refine.body import pose_sequence
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.contact_refit import wants_refit
from htd_refine.optim.energy_contact import ContactEnergyConfig
from tests.helpers.walks import exact_cues

ON = ContactEnergyConfig.on()  # refits (round 5)
FIXED = replace(ON, ground_refit=False)  # round 4: the init's plane


def _config(contact, **kw):
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False, **kw)
    return replace(rc, energy=replace(rc.energy, contact=contact))


def test_refit_only_for_a_fitted_ground():
    class T:
        normal = torch.zeros(3)
        ground_weight = 1.0

    on = ON
    assert ON.ground_refit and wants_refit(T(), on, "auto") and wants_refit(T(), on, "AUTO")
    assert not wants_refit(T(), FIXED, "auto")  # not asked for
    assert not wants_refit(T(), on, 0.1) and not wants_refit(T(), on, None)  # a given ground is the ground
    assert not wants_refit(None, on, "auto")


def _standing_3cm_low(frames: int):
    """(body, truth, init, cues): a person standing, the init 3 cm too low everywhere, the keypoints the truth's and
    the other cues the init's."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    gt = standing(frames)
    tr = gt.transl.copy()
    tr[:, 1] -= 0.03
    seq = gt.replace(transl=tr)
    return body, gt, seq, exact_cues(body, seq).replace(kp2d=exact_cues(body, gt).kp2d)


def test_the_ground_follows_the_solved_feet_not_the_init():
    """The init stands 3 cm too low everywhere; the keypoints are the truth's. The init's plane pulls the solved
    feet down against the keypoints; the refitted plane is the truth's floor and the feet stay on it."""
    body, gt, seq, cues = _standing_3cm_low(60)
    floor = float(pose_sequence(body, gt).feet[..., 1].min())
    kw = dict(postproc=False, guard=False)
    fixed = refine(seq, body, cues, _config(FIXED, **kw))
    refit = refine(seq, body, cues, _config(ON, **kw))
    low = lambda r: float(pose_sequence(body, r.sequence).feet[..., 1].min())  # noqa: E731
    info = refit.solver["contact_refit"]
    assert info["refit"] and abs(info["height_m"] - floor) < 0.005, (info, floor)
    assert abs(info["before"]["height_m"] - (floor - 0.03)) < 0.005, info  # the init's plane
    assert abs(low(refit) - floor) < 0.004, (low(refit), floor)
    assert abs(low(refit) - floor) < abs(low(fixed) - floor) - 0.002, (low(refit), low(fixed), floor)


def test_pass2_keeps_the_ground_only_where_the_refit_fits():
    """Round 7 (``refit_max_rms``): a refit whose inliers scatter beyond the limit runs pass 2 without the ground
    part (the velocity part and p are kept); within it, or with no limit, the refitted term is used as it is."""
    from htd_refine.optim.contact_refit import pass2_term
    from htd_refine.optim.energy_contact import ContactTerm

    term = ContactTerm(torch.ones(5, 4, dtype=torch.float64), 3000.0, 3e5, normal=torch.tensor([0.0, 1.0, 0.0]))
    fit = {"refit": True, "rms_m": 0.031}
    same, dropped = pass2_term(term, fit, None)
    assert same is term and not dropped
    same, dropped = pass2_term(term, {**fit, "rms_m": 0.01}, 0.015)
    assert same is term and not dropped
    out, dropped = pass2_term(term, fit, 0.015)
    assert dropped and out.ground_weight == 0.0 and out.weight == term.weight and out.p is term.p
    assert pass2_term(term, {"refit": False}, 0.015) == (term, False)  # no refit: the init's plane stays


def test_pass1_cap_and_the_refit_gate_in_the_solve():
    """``pass1_iters`` caps pass 1's LM iterations; the refit's rms is reported and, past ``refit_max_rms``,
    pass 2's ground part is dropped (a limit of 0 m drops it on any fit)."""
    from htd_refine.optim.contact_trials import with_trials

    body, _, seq, cues = _standing_3cm_low(40)
    kw = dict(postproc=False, guard=False)
    capped = refine(seq, body, cues, _config(replace(ON, pass1_iters=1), **kw)).solver["contact_refit"]
    assert capped["pass1_iters"] <= 1 + SolverConfig().lm.chord_steps, capped
    assert capped["rms_m"] >= 0.0 and not capped["ground_dropped"]
    gated = refine(seq, body, cues, _config(replace(with_trials(ON), refit_max_rms=0.0), **kw)).solver["contact_refit"]
    assert gated["ground_dropped"], gated
    clamped = refine(seq, body, cues, _config(replace(ON, refit_tilt_clamp_deg=0.0), **kw)).solver["contact_refit"]
    assert clamped["refit"] and clamped["tilt_deg"] < 1e-6, clamped


def test_the_rejected_opt_ins_are_out_of_the_public_config():
    """Round 8: the rejected fields live in :class:`ContactTrials` only; a plain config reads as each one off, and
    a trials config with them None refines bit-identically to the plain one."""
    from dataclasses import fields

    from htd_refine.optim.contact_trials import TRIAL_FIELDS, ContactTrials, with_trials
    from tests.optim.test_ground import standing

    assert set(TRIAL_FIELDS) == {"lm_ftol", "ground_max_rms", "refit_max_rms", "refit_tilt_deg", "reg_target_sigma",
                                 "reg_adapt"}  # the last two: round 11's E_reg trials (optim/reg_target.py)
    assert not set(TRIAL_FIELDS) & {f.name for f in fields(ContactEnergyConfig)}
    assert isinstance(with_trials(ON), ContactTrials) and with_trials(ON).as_dict() == {
        **ON.as_dict(), **{k: None for k in TRIAL_FIELDS}}
    body = SkeletonBody("smpl")
    gt = standing(30)
    cues = exact_cues(body, gt)
    kw = dict(postproc=False, guard=False)
    a = refine(gt, body, cues, _config(ON, **kw)).sequence
    b = refine(gt, body, cues, _config(with_trials(ON), **kw)).sequence
    assert torch.equal(torch.as_tensor(a.body_pose), torch.as_tensor(b.body_pose))
    assert torch.equal(torch.as_tensor(a.transl), torch.as_tensor(b.transl))
