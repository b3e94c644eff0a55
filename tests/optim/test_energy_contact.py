"""The soft contact / ground term of the LM energy (issue 21, round 3): residual form, a sliding planted foot held,
a jump untouched, a clean input clean, feet kept above the ground."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from htd_refine.body import pose_sequence
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics.feet import Ground
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.body64 import as_float64_body
from htd_refine.optim.energy import CueTensors, EnergyWeights
from htd_refine.optim.energy_contact import ContactEnergyConfig, contact_probability, make_contact_term
from htd_refine.optim.solver_lm import Problem, gn_system
from tests.helpers.feet import sliding_planted_foot
from tests.helpers.walks import exact_cues, make_walk

ON = ContactEnergyConfig.on()  # the tuned (opt-in) setting
OFF = ContactEnergyConfig()  # the default: off
F64 = torch.float64
PARAMS = ("body_pose", "global_orient", "transl")


def test_the_term_is_off_by_default():
    assert not ContactEnergyConfig().active and not RefineConfig().energy.contact.active and ON.active


def _config(contact=ON, **kw):
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False, **kw)
    return replace(rc, energy=replace(rc.energy, contact=contact))


def _speeds(body, seq):
    f = pose_sequence(body, seq).feet.double().numpy()
    return np.linalg.norm(np.diff(f, axis=0), axis=-1) * seq.fps  # (T-1, 4) m/s


def test_residual_form_gives_the_energy_and_its_gradient():
    """The banded system's E and g (half the gradient) equal the true energy's, chunked or not."""
    body = as_float64_body(SkeletonBody("smpl"))
    seq = make_walk(40, pose_noise=0.02)
    cues = exact_cues(SkeletonBody("smpl"), seq)
    d = seq.torch(dtype=F64)
    init = {k: d[k] for k in PARAMS}
    with torch.no_grad():
        low = float(body(init["global_orient"], init["body_pose"], init["transl"]).feet[..., 1].min())
    cfg = replace(ON, erode=0, speed=0.6)  # some contact on this noisy walk
    term = make_contact_term(body, init, None, seq.fps, d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel, dtype=F64),
                             cfg, Ground(low + 0.01))  # 1 cm above the lowest point: the one-sided part is active
    assert term is not None and term.normal is not None
    x0 = torch.cat([init[k] for k in PARAMS], 1)
    prob = Problem(body, 69, None, x0, d["R_w2c"], d["t_w2c"], d["K"], seq.fps, CueTensors.from_cues(cues, dtype=F64),
                   EnergyWeights(), "all", contact=term)
    x = x0 + 0.01 * torch.randn(x0.shape, generator=torch.Generator().manual_seed(0), dtype=F64)
    E, terms = prob.energy(x)
    assert terms["contact"] > 0 and terms["ground"] > 0
    xr = x.clone().requires_grad_(True)
    prob.energy(xr)[0].backward()
    for chunk in (7, 1000):
        Es, g, _ = gn_system(prob, x, chunk=chunk)
        assert float(Es) == pytest.approx(float(E), rel=1e-10)
        assert float((2 * g - xr.grad).abs().max()) < 1e-8 * float(xr.grad.abs().max())
    # the same with most of w_c along the camera ray only
    vel = torch.as_tensor(cues.vel, dtype=F64)
    prob.contact = make_contact_term(body, init, None, seq.fps, d["R_w2c"], d["t_w2c"], vel, replace(cfg, lateral=0.2),
                                     Ground(low + 0.01))
    E = prob.energy(x)[0]
    xr = x.clone().requires_grad_(True)
    prob.energy(xr)[0].backward()
    H_fd = []
    for chunk in (7, 1000):
        Es, g, Hb = gn_system(prob, x, chunk=chunk)
        H_fd.append(Hb)
        assert float(Es) == pytest.approx(float(E), rel=1e-10)
        assert float((2 * g - xr.grad).abs().max()) < 1e-8 * float(xr.grad.abs().max())
    assert float((H_fd[0] - H_fd[1]).abs().max()) < 1e-8 * float(H_fd[1].abs().max())


def test_contact_probability_is_soft_in_speed_and_height():
    T = 20
    feet = np.zeros((T, 4, 3))
    feet[:, 2:, 1] = 0.2  # the right foot 20 cm up
    speed = np.tile([0.0, 0.3, 0.0, 0.0], (T, 1))
    p, ground, info = contact_probability(feet, speed, 30.0, Ground(0.0), ContactEnergyConfig(1.0, 1.0, 0.3, 0.05))
    assert ground is not None and info["used"]
    assert np.allclose(p[:, 0], 1.0) and np.allclose(p[:, 1], 0.5)  # half at v = v0
    assert (p[:, 2:] < 0.01).all()  # far above the ground: no contact
    _, g_none, _ = contact_probability(feet, speed, 30.0, None, ContactEnergyConfig(1.0, 1.0))
    assert g_none is None


def test_sliding_planted_foot_is_held():
    """The init slides a planted foot at 0.2 m/s (its keypoints too); the velocity cue says still: the term stops it."""
    body, seq, cues = sliding_planted_foot(truth_keypoints=False)
    v0 = _speeds(body, seq)[22:48, :2]
    assert v0.mean() > 0.18
    off = _speeds(body, refine(seq, body, cues, _config(OFF, postproc=False, guard=False)).sequence)
    on = _speeds(body, refine(seq, body, cues, _config(replace(ON, dead_speed=None), postproc=False,
                                                       guard=False)).sequence)
    assert off[22:48, :2].mean() > 0.18  # without the term the keypoints carry the foot along
    assert on[22:48, :2].mean() < 0.1 and on[22:48, :2].max() < 0.15, on[22:48, :2]
    assert on[:, 2:].max() < 0.02  # the still right foot stays still
    # the default dead zone (0.1 m/s) holds only the speed beyond it: the slide the keypoints carry slows below
    # the pops' 0.2 m/s, not to a stop
    dz = _speeds(body, refine(seq, body, cues, _config(postproc=False, guard=False)).sequence)
    assert 0.1 < dz[22:48, :2].mean() < 0.16 and dz[22:48, :2].max() < 0.2, dz[22:48, :2]
    assert dz[:, 2:].max() < 0.1  # speeds below the dead zone are free: the still foot moves, but slower than it


def test_jump_without_contact_is_untouched():
    """Hops forward (feet never slower than 1 m/s, never on a floor): no contact, no usable ground, so the term
    changes nothing (within 1 mm)."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    seq = standing(60)
    t = np.arange(60) / seq.fps
    tr = seq.transl.copy()
    tr[:, 0] += 1.2 * t
    tr[:, 1] += 0.3 + 0.4 * np.abs(np.sin(np.pi * t / 0.6))
    seq = seq.replace(transl=tr.astype(np.float32))
    cues = exact_cues(body, seq)
    a = refine(seq, body, cues, _config(OFF, postproc=False, guard=False))
    b = refine(seq, body, cues, _config(postproc=False, guard=False))
    assert b.solver["contact_energy"]["mean_p"] == 0.0
    ja, jb = pose_sequence(body, a.sequence).joints, pose_sequence(body, b.sequence).joints
    assert float((ja - jb).norm(dim=-1).max()) < 0.001


def test_clean_input_stays_clean_with_the_term():
    """Exact motion, exact cues: back within 1 mm, the ground within 5 mm of the feet's floor."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    seq = standing()
    o = pose_sequence(body, seq)
    cues = exact_cues(body, seq)
    res = refine(seq, body, cues, _config())
    o2 = pose_sequence(body, res.sequence)
    assert float((o2.joints - o.joints).norm(dim=-1).max()) < 0.001
    info = res.solver["contact_energy"]
    assert info["used"] and abs(info["height_m"] - float(o.feet[..., 1].min())) < 0.005, info


def test_clean_input_stays_clean_with_the_velocity_part():
    """Round 10's condition 2 for ``ContactEnergyConfig.velocity()``: exact motion, exact cues come back within
    1 mm (joints and foot points), and the ground the post-processing finds within 5 mm of the feet's floor; the
    term fits no ground of its own and runs one solve (no refit)."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    seq = standing()
    o = pose_sequence(body, seq)
    res = refine(seq, body, exact_cues(body, seq), _config(ContactEnergyConfig.velocity()))
    o2 = pose_sequence(body, res.sequence)
    assert float((o2.joints - o.joints).norm(dim=-1).max()) < 0.001
    assert float((o2.feet - o.feet).norm(dim=-1).max()) < 0.001
    info = res.solver["contact_energy"]
    assert not info["used"] and info["mean_p"] > 0.5, info  # feet held, no term ground
    assert not (res.solver.get("contact_refit") or {}).get("refit")
    g = res.contact["ground"]
    assert g["used"] and abs(g["height_m"] - float(o.feet[..., 1].min())) < 0.005, g


def test_feet_below_the_ground_are_raised():
    """An init whose feet sink 3 cm below the floor the other frames stand on (its cues say so too) comes up."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    gt = standing()
    tr = gt.transl.copy()
    tr[30:60, 1] -= 0.03  # the init sinks on frames 30..59 (its keypoints too)
    seq = gt.replace(transl=tr)
    cues = exact_cues(body, seq)
    floor = float(pose_sequence(body, gt).feet[..., 1].min())
    # guard off: the input's keypoints agree with the sunk init, so the guard would hand the input back
    off = pose_sequence(body, refine(seq, body, cues, _config(OFF, postproc=False, guard=False)).sequence)
    on = pose_sequence(body, refine(seq, body, cues, _config(postproc=False, guard=False)).sequence)
    depth = lambda o: floor - float(o.feet[35:55, :, 1].min())  # noqa: E731
    assert depth(off) > 0.025  # the keypoints hold the sunk init down without the term
    assert depth(on) < 0.01, (depth(on), depth(off))  # 3 cm -> under 1 cm, against its own keypoints


def test_dead_zone_residual_gives_the_energy_and_its_gradient():
    """With a dead zone on the held speed (``dead_speed``) the banded system's E and g still equal the true
    energy's; speeds below v_d cost nothing."""
    from htd_refine.optim.energy_contact import _rho

    v2 = torch.tensor([0.0, 0.01**2, 0.05**2, 0.2**2], dtype=F64)
    assert torch.allclose(_rho(v2, None, 0.05), torch.tensor([0.0, 0.0, 0.0, 0.15**2], dtype=F64))
    v = torch.zeros(3, dtype=F64, requires_grad=True)  # a foot at rest: a finite (zero) gradient, not 0·∞
    _rho(v.square().sum()[None], None, 0.05).sum().backward()
    assert torch.isfinite(v.grad).all()
    body = as_float64_body(SkeletonBody("smpl"))
    seq = make_walk(40, pose_noise=0.02)
    cues = exact_cues(SkeletonBody("smpl"), seq)
    d = seq.torch(dtype=F64)
    init = {k: d[k] for k in PARAMS}
    cfg = replace(ON, erode=0, speed=0.6, dead_speed=0.05, ground_weight=0.0)
    term = make_contact_term(body, init, None, seq.fps, d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel, dtype=F64),
                             cfg, None)
    x0 = torch.cat([init[k] for k in PARAMS], 1)
    prob = Problem(body, 69, None, x0, d["R_w2c"], d["t_w2c"], d["K"], seq.fps, CueTensors.from_cues(cues, dtype=F64),
                   EnergyWeights(), "all", contact=term)
    x = x0 + 0.01 * torch.randn(x0.shape, generator=torch.Generator().manual_seed(0), dtype=F64)
    E, terms = prob.energy(x)
    assert terms["contact"] > 0
    xr = x.clone().requires_grad_(True)
    prob.energy(xr)[0].backward()
    Es, g, H = gn_system(prob, x, chunk=7)
    g, H = g.clone(), H.clone()  # the system may reuse its buffers
    assert float(Es) == pytest.approx(float(E), rel=1e-10)
    assert float((2 * g - xr.grad).abs().max()) < 1e-8 * float(xr.grad.abs().max())
    # the dead zone's curvature along the velocity (radial_curvature): the same E and g, a larger matrix
    prob.contact = replace(term, radial=not term.radial)
    Es2, g2, H2 = gn_system(prob, x, chunk=7)
    assert float(Es2) == pytest.approx(float(E), rel=1e-10) and torch.allclose(g2, g, rtol=1e-10, atol=1e-12)
    extra = (H if term.radial else H2) - (H2 if term.radial else H)
    assert float(extra.abs().max()) > 0 and float(torch.diagonal(extra[:, 0], dim1=-2, dim2=-1).min()) >= -1e-6


def test_radial_curvature_converges_in_fewer_steps():
    """A planted foot sliding at 0.2 m/s with the dead zone: the full curvature along the velocity (``on()``)
    reaches an energy no higher than the IRLS matrix's in fewer LM steps (dev pool: 5+14 against 62+54)."""
    body, seq, cues = sliding_planted_foot(truth_keypoints=False)
    runs = {}
    for radial in (True, False):
        cfg = replace(ON, ground_weight=0.0, radial_curvature=radial)  # one solve: the velocity part only
        r = refine(seq, body, cues, _config(cfg, postproc=False, guard=False))
        runs[radial] = (float(r.history["total"][-1]), r.iters)
    (e1, n1), (e0, n0) = runs[True], runs[False]
    assert ON.radial_curvature and e1 <= e0 * (1 + 1e-6) and n1 < n0, runs


def test_ground_tilt_limit_falls_back_to_a_level_plane():
    """Planted feet on a 5° slope: the default fit keeps the slope, ``ground_tilt_deg=2`` a level plane."""
    T = 60
    rng = np.random.default_rng(0)
    xz = rng.uniform(-1.0, 1.0, (T, 4, 2))
    feet = np.stack((xz[..., 0], np.tan(np.radians(5.0)) * xz[..., 0], xz[..., 1]), -1)
    speed = np.zeros((T, 4))
    cfg = ContactEnergyConfig(1.0, 1.0)
    _, g, _ = contact_probability(feet, speed, 30.0, "auto", cfg)
    _, g2, _ = contact_probability(feet, speed, 30.0, "auto", replace(cfg, ground_tilt_deg=2.0))
    assert abs(g.tilt_deg() - 5.0) < 0.5 and g2.tilt_deg() < 1e-6, (g.tilt_deg(), g2.tilt_deg())


def test_a_scattered_fit_runs_no_ground_part():
    """Planted feet scattered by 10 cm (sd) about a level floor: ``ground_max_rms=0.05`` drops the term's ground (its
    height factor), a tight floor keeps it; a given ground is always used. (A rejected opt-in: a
    :class:`~htd_refine.optim.contact_trials.ContactTrials` field.)"""
    from htd_refine.optim.contact_trials import ContactTrials

    T = 60
    rng = np.random.default_rng(1)
    feet = np.zeros((T, 4, 3))
    feet[..., 0], feet[..., 2] = rng.uniform(-1, 1, (T, 4)), rng.uniform(-1, 1, (T, 4))
    speed = np.zeros((T, 4))
    cfg = ContactTrials(1.0, 1.0, ground_max_rms=0.05)
    tight = feet.copy()
    tight[..., 1] = rng.normal(0.0, 0.005, (T, 4))
    feet[..., 1] = rng.normal(0.0, 0.1, (T, 4))
    _, g, info = contact_probability(feet, speed, 30.0, "auto", cfg)
    _, g_any, _ = contact_probability(feet, speed, 30.0, "auto", replace(cfg, ground_max_rms=None))
    _, g_tight, _ = contact_probability(tight, speed, 30.0, "auto", cfg)
    _, g_given, _ = contact_probability(feet, speed, 30.0, 0.0, cfg)
    assert g is None and not info["used"] and "ground_max_rms" in info["why"], info
    assert g_any is not None and g_any.rms_m > 0.05 and g_tight is not None and g_given is not None


def test_onset_ramp_is_linear_and_never_above_p():
    """``ramp=k``: a contact's held weight rises over 2k + 1 frames inside it and falls the same way; never above p."""
    from htd_refine.optim.energy_contact import _erode, _ramp

    p = np.zeros((30, 4))
    p[8:22] = 1.0
    r = _ramp(p, 2)
    assert np.all(r <= p + 1e-12) and r.shape == p.shape
    assert np.allclose(r[8:14, 0], [0.2, 0.4, 0.6, 0.8, 1.0, 1.0]) and np.allclose(r[16:22, 0][::-1], r[8:14, 0])
    assert np.array_equal(_ramp(p, 0), p)
    speed = np.where(p > 0, 0.0, 1.0)  # still on frames 8..21, fast elsewhere
    got, _, _ = contact_probability(np.zeros((30, 4, 3)), speed, 30.0, None, ContactEnergyConfig(1.0, 0.0, ramp=2))
    assert np.allclose(got, _ramp(_erode(p, 1), 2)) and got[9, 0] == pytest.approx(0.2)  # erosion (1), ramp
