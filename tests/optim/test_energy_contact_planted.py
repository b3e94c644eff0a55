"""The soft contact term's ground part needs planted feet (``ContactEnergyConfig.ground_min_planted``, issue 21,
round 8b): a clip with no planted frame runs no ground part; a clip with planted feet is refined as before."""
from dataclasses import replace

import numpy as np

from htd_refine.body import pose_sequence
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.energy_contact import ContactEnergyConfig, contact_probability
from tests.helpers.feet import sliding_planted_foot


def _walk_feet(T: int = 200, slow_every: int = 25, scatter: float = 0.06):
    """Foot points (T,4,3) of a walk about a level floor (heights' sd ``scatter``, m) that swings on every frame but
    one in ``slow_every`` (a swing's turning point): speeds (T,4) 1 m/s, 0 there."""
    rng = np.random.default_rng(0)
    feet = np.zeros((T, 4, 3))
    feet[..., 0] = np.linspace(0, 5, T)[:, None]
    feet[..., 1] = 0.02 + rng.normal(0.0, scatter, (T, 4))
    speed = np.ones((T, 4))
    speed[::slow_every] = 0.0
    return feet, speed


def test_no_planted_frame_runs_no_ground_part():
    feet, speed = _walk_feet()
    cfg = ContactEnergyConfig.on()
    _, g_before, info_before = contact_probability(feet, speed, 30.0, "auto", replace(cfg, ground_min_planted=None))
    assert g_before is not None and info_before["used"]  # without the rule: a ground fitted to the slow frames
    p, g, info = contact_probability(feet, speed, 30.0, "auto", cfg)
    assert g is None and not info["used"] and "ground_min_planted" in info["why"], info
    assert info["planted_foot_frames"] < 10
    p_before, _, _ = contact_probability(feet, speed, 30.0, "auto", replace(cfg, ground_min_planted=None))
    assert np.array_equal(p, p_before)  # p (the velocity part's weight) is kept
    _, g_given, _ = contact_probability(feet, speed, 30.0, 0.0, cfg)
    assert g_given is not None  # a given ground is always used


def test_a_tight_fit_keeps_its_ground_part():
    """``ground_sparse_rms``: few planted frames on a floor they agree on (a run) keep the ground part; the same
    frames scattered beyond it (a walk's slow swing moments) do not."""
    cfg = ContactEnergyConfig.on()
    assert cfg.ground_min_planted == 0.01 and cfg.ground_sparse_rms == 0.035
    tight, speed = _walk_feet(scatter=0.005)
    _, g_tight, info_tight = contact_probability(tight, speed, 30.0, "auto", cfg)
    assert g_tight is not None and info_tight["used"] and info_tight["planted_foot_frames"] < 10, info_tight
    loose, _ = _walk_feet(scatter=0.06)
    _, g_loose, info_loose = contact_probability(loose, speed, 30.0, "auto", cfg)
    assert g_loose is None and info_loose["points"] >= 10 and info_loose["rms_m"] > 0.035, info_loose


def test_planted_feet_are_refined_as_before():
    """A person standing with a sliding planted foot: ``on()``'s rule (even without its rms condition) keeps the
    ground; the refine is bit-identical to round 8's ``on()``."""
    body, seq, cues = sliding_planted_foot(T=40, a=10, b=28)
    outs = []
    for rule in (None, 0.01):
        contact = ContactEnergyConfig.on(ground_min_planted=rule, ground_sparse_rms=None)
        rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False, postproc=False)
        rc = replace(rc, energy=replace(rc.energy, contact=contact))
        res = refine(seq, body, cues, rc)
        outs.append((pose_sequence(body, res.sequence).joints.numpy(), res.solver["contact_energy"]))
    assert outs[1][1]["used"] and outs[1][1]["planted_foot_frames"] >= 10, outs[1][1]
    assert np.array_equal(outs[0][0], outs[1][0])
