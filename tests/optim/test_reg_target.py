"""Round 11's E_reg trials (issue 21, :mod:`htd_refine.optim.reg_target`; benchmark-only, ``ContactTrials``)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from htd_refine.body import pose_sequence
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.contact_trials import ContactTrials
from htd_refine.optim.reg_target import lowpass_target, smooth_rotvecs
from tests.helpers.walks import exact_cues, make_walk


def _config(**trial):
    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    return replace(rc, energy=replace(rc.energy, contact=ContactTrials(**trial)))


def test_rotations_are_smoothed_as_quaternions_and_kept_near_their_own_coordinates():
    """Same rotations as SciPy's quaternion smoothing (bench.filters), but near π the axis-angle vector is the one
    nearest the input's (E_reg compares coordinates: a wrap must not read as a 2π jump)."""
    from htd_refine.bench.filters import smooth_rotvecs as reference

    rng = np.random.default_rng(0)
    rv = rng.normal(size=(60, 4, 3)) * 0.2
    rv[:, 0] = np.array([0.0, 0.0, 3.1]) + rng.normal(size=(60, 3)) * 0.05  # an orientation around π
    out = smooth_rotvecs(rv, 2.0)
    ref = reference(rv, lambda x: gaussian_filter1d(x, 2.0, axis=0, mode="nearest"))
    diff = Rotation.from_rotvec(out.reshape(-1, 3)).inv() * Rotation.from_rotvec(ref.reshape(-1, 3))
    assert diff.magnitude().max() < 1e-9
    assert np.abs(out[:, 0] - rv[:, 0]).max() < 0.5 < np.abs(ref[:, 0] - rv[:, 0]).max()
    const = np.repeat(rv[:1], 60, axis=0)
    assert np.abs(smooth_rotvecs(const, 2.0) - const).max() < 1e-12


def test_lowpass_target_filters_translation_and_keeps_other_keys():
    T = 40
    f64 = torch.float64
    init = {"body_pose": torch.zeros(T, 6, dtype=f64), "global_orient": torch.zeros(T, 3, dtype=f64),
            "transl": torch.zeros(T, 3, dtype=f64), "other": torch.ones(2)}
    init["transl"][20, 0] = 1.0
    out = lowpass_target(init, 2.0)
    assert out["other"] is init["other"] and lowpass_target(init, 0.0) is init
    assert abs(float(out["transl"][20, 0]) - 1 / (2.0 * np.sqrt(2 * np.pi))) < 1e-3  # the kernel's peak
    assert abs(float(out["transl"][:, 0].sum()) - 1.0) < 1e-9


def test_clean_input_stays_clean_with_the_adaptive_weight():
    """Round 11's condition 2 for ``reg_adapt``: an exact motion with exact cues has the cue's jerk power, so the
    weight stays the paper's and the result comes back within 1 mm, its ground within 5 mm of its floor."""
    from tests.optim.test_ground import standing

    body = SkeletonBody("smpl")
    seq = standing()
    o = pose_sequence(body, seq)
    res = refine(seq, body, exact_cues(body, seq), _config(reg_adapt=True))
    o2 = pose_sequence(body, res.sequence)
    assert float((o2.joints - o.joints).norm(dim=-1).max()) < 0.001
    assert float((o2.feet - o.feet).norm(dim=-1).max()) < 0.001
    g = res.contact["ground"]
    assert g["used"] and abs(g["height_m"] - float(o.feet[..., 1].min())) < 0.005, g


def _scale_of(seq, body, cues) -> float:
    """The factor on λ_reg, as the refine reports it (``result.start["reg_adapt"]``)."""
    return refine(seq, body, cues, _config(reg_adapt=True)).start["reg_adapt"]["scale"]


def test_the_weight_falls_for_a_jittery_init_only():
    """A white-jittered init (HMR jitter) has more jerk power than the exact cues: λ_reg falls below the paper's;
    the clean walk keeps it (factor 1), and the jittered init's result is closer to the truth than the default's."""
    body = SkeletonBody("smpl")
    clean = make_walk(T=90)
    cues = exact_cues(body, clean)
    assert _scale_of(clean, body, cues) == 1.0
    noisy = make_walk(T=90, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    assert _scale_of(noisy, body, cues) < 0.5
    truth = pose_sequence(body, clean).joints
    err = {}
    for name, rc in (("paper", _config()), ("adapt", _config(reg_adapt=True))):
        out = pose_sequence(body, refine(noisy, body, cues, rc).sequence).joints
        err[name] = float((out - truth).norm(dim=-1).mean())
    assert err["adapt"] < err["paper"], err


def test_per_column_reg_weights_give_the_energy_and_its_gradient():
    """``Problem.reg_cols`` (θ's pull scaled, ``reg_adapt="pose"``): the banded system's E and g equal the true
    energy's, and E_reg is the weighted sum."""
    from htd_refine.optim.body64 import as_float64_body
    from htd_refine.optim.energy import CueTensors, EnergyWeights
    from htd_refine.optim.solver_lm import Problem, gn_system

    f64 = torch.float64
    body = as_float64_body(SkeletonBody("smpl"))
    seq = make_walk(40, pose_noise=0.02)
    cues = exact_cues(SkeletonBody("smpl"), seq)
    d = seq.torch(dtype=f64)
    x0 = torch.cat([d[k] for k in ("body_pose", "global_orient", "transl")], 1)
    prob = Problem(body, 69, None, x0, d["R_w2c"], d["t_w2c"], d["K"], seq.fps, CueTensors.from_cues(cues, dtype=f64),
                   EnergyWeights(), "all")
    cols = torch.ones(75, dtype=f64)
    cols[:69] = 0.2
    prob.reg_cols = cols
    x = x0 + 0.01 * torch.randn(x0.shape, generator=torch.Generator().manual_seed(0), dtype=f64)
    E, terms = prob.energy(x)
    dx = x - x0
    assert float(terms["reg"]) == pytest.approx(float((cols * dx * dx).sum() / 40), rel=1e-10)
    xr = x.clone().requires_grad_(True)
    prob.energy(xr)[0].backward()
    Es, g, _ = gn_system(prob, x)
    assert float(Es) == pytest.approx(float(E), rel=1e-10)
    assert float((2 * g - xr.grad).abs().max()) < 1e-8 * float(xr.grad.abs().max())


def test_joint_subset_modes_scale_only_their_columns():
    """``reg_adapt="limbs"`` (and ``"legs"``, ``"pose"``) scale λ_reg on those joints' θ columns only, through
    ``Problem.reg_cols``; the scalar λ_reg is untouched, and a clean motion keeps the paper's weight."""
    from htd_refine.optim.body64 import as_float64_body
    from htd_refine.optim.energy import CueTensors, EnergyWeights
    from htd_refine.optim.refine_lm import _adapt_reg
    from htd_refine.optim.reg_target import LIMB_JOINTS
    from htd_refine.optim.solver_lm import Problem

    assert LIMB_JOINTS == (0, 1, 3, 4, 15, 16, 17, 18)  # hips, knees, shoulders, elbows (SMPL joint − 1)
    seen = {}

    class _St:
        start_info = seen

        class config:
            class energy:
                contact = ContactTrials(reg_adapt="limbs")

    body = SkeletonBody("smpl")
    clean = make_walk(T=60)
    cues = exact_cues(body, clean)
    for seq, expect_cols in ((clean, False), (make_walk(T=60, pose_noise=0.03, root_noise=0.015), True)):
        d = seq.torch(dtype=torch.float64)
        x0 = torch.cat([d[k] for k in ("body_pose", "global_orient", "transl")], 1)
        prob = Problem(as_float64_body(body), 69, None, x0, d["R_w2c"], d["t_w2c"], d["K"], seq.fps,
                       CueTensors.from_cues(cues, dtype=torch.float64), EnergyWeights(), "all")
        _adapt_reg(_St, prob, x0)
        assert prob.weights.reg == EnergyWeights().reg  # the scalar weight is untouched in the subset modes
        if not expect_cols:
            assert seen["reg_adapt"]["scale"] > 0.999  # exact cues of the same motion: no excess (float32 cues)
            assert prob.reg_cols is None or bool((prob.reg_cols > 0.999).all())
            continue
        k = seen["reg_adapt"]["scale"]
        assert k < 1.0
        cols = prob.reg_cols.view(-1)
        limb = [3 * j + c for j in LIMB_JOINTS for c in range(3)]
        assert torch.allclose(cols[limb], torch.full((len(limb),), k, dtype=cols.dtype))
        rest = [i for i in range(75) if i not in limb]
        assert bool((cols[rest] == 1.0).all())
