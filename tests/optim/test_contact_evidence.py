"""The keypoints' evidence of a planted foot (issue 21, round 4): a static world point's image motion against the
ankle keypoint's, in units of the keypoint's noise."""
import numpy as np

from htd_refine.conventions import project, world_to_camera
from htd_refine.optim.contact_evidence import _filter_gain, evidence_factor, keypoint_motion_z


def _camera(T, moving=True):
    """A camera 4 m in front of the origin, panning and moving sideways (or still); K 1000 px."""
    R = np.zeros((T, 3, 3))
    t = np.zeros((T, 3))
    for i in range(T):
        a = 0.01 * i if moving else 0.0
        c, s = np.cos(a), np.sin(a)
        R[i] = [[c, 0, -s], [0, 1, 0], [s, 0, c]]
        C = np.array([0.02 * i if moving else 0.0, 1.0, -4.0])
        t[i] = -R[i] @ C
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return R, t, K


def _keypoints(ankles, R, t, K, noise_px, seed=0):
    T = ankles.shape[0]
    kp = np.zeros((T, 17, 2))
    kp[:, 15:17] = project(world_to_camera(ankles, R, t), K)
    kp += np.random.default_rng(seed).normal(0, noise_px, kp.shape)
    return kp, np.full((T, 17), 0.9)


def test_static_foot_under_a_moving_camera_is_planted_and_a_moving_one_is_not():
    T = 120
    R, t, K = _camera(T)
    ankles = np.zeros((T, 2, 3))
    ankles[:, 1, 0] = 0.2
    truth = ankles.copy()
    truth[60:, 1, 0] += 0.3 * (np.arange(T - 60) / 30.0)  # the right foot walks off at 0.3 m/s from frame 60
    kp, conf = _keypoints(truth, R, t, K, 1.0)
    z = keypoint_motion_z(kp, conf, ankles, R, t, K)  # the init says both feet are still
    assert z.shape == (T, 2) and np.isfinite(z).all()
    assert np.median(z[:, 0]) < 1.6 and np.percentile(z[:, 0], 95) < 3.0  # a static foot: noise only
    assert np.median(z[:60, 1]) < 1.6
    assert (z[65:, 1] > 4.5).all()  # 0.3 m/s at 4 m: ≈ 2.5 px/frame, far beyond the noise
    f = evidence_factor(z, 3.0)
    assert f.shape == (T, 4) and (f[65:, 2:] == 0).all() and np.median(f[:, :2]) == 1.0


def test_noise_scale_and_confidence():
    """z is in units of the noise: ten times the noise (estimated from the keypoints) gives the same z; a keypoint
    below the confidence floor gives no evidence (NaN, factor 1)."""
    T = 90
    R, t, K = _camera(T, moving=False)
    ankles = np.zeros((T, 2, 3))
    z1 = keypoint_motion_z(*_keypoints(ankles, R, t, K, 0.8), ankles, R, t, K)
    z10 = keypoint_motion_z(*_keypoints(ankles, R, t, K, 8.0), ankles, R, t, K)
    assert np.allclose(z1, z10, rtol=1e-6)
    kp, conf = _keypoints(ankles, R, t, K, 1.0)
    conf[30:40, 15] = 0.1
    z = keypoint_motion_z(kp, conf, ankles, R, t, K)
    assert np.isnan(z[31:40, 0]).all() and np.isfinite(z[:, 1]).all()
    assert (evidence_factor(z, 3.0)[31:40, :2] == 1.0).all()


def test_filter_gain_is_the_std_of_filtered_white_noise():
    rng = np.random.default_rng(1)
    from htd_refine.optim.ground import _gauss

    n = rng.normal(size=(20000, 1))
    r = _gauss(np.diff(n, axis=0), 1.5)[50:-50]
    assert abs(r.std() / _filter_gain(1.5) - 1.0) < 0.05


def test_the_term_holds_a_foot_its_keypoints_keep_still_and_frees_one_they_move():
    """The init slides a planted foot at 0.2 m/s and the velocity cue says still. Keypoints still (the truth's):
    the evidence keeps p and the term holds the foot. Keypoints moving with the init: the term alone would hold
    it against them (tests/optim/test_energy_contact.py); with the evidence it follows them."""
    from dataclasses import replace

    from htd_refine.optim import RefineConfig, SolverConfig, refine
    from htd_refine.optim.energy_contact import ContactEnergyConfig
    from tests.helpers.feet import sliding_planted_foot
    from tests.optim.test_energy_contact import _speeds

    rc = RefineConfig(solver=SolverConfig(method="lm"), progress=False, postproc=False, guard=False)
    rc = replace(rc, energy=replace(rc.energy, contact=ContactEnergyConfig.on(evidence=3.0)))
    body, seq, cues = sliding_planted_foot(truth_keypoints=True)
    res = refine(seq, body, cues, rc)
    assert res.solver["contact_energy"]["evidence_mean"] > 0.9
    held = _speeds(body, res.sequence)[22:48, :2]
    assert held.mean() < 0.1, held
    body, seq, cues = sliding_planted_foot(truth_keypoints=False)
    res = refine(seq, body, cues, rc)
    assert res.solver["contact_energy"]["evidence_mean"] < 0.85
    freed = _speeds(body, res.sequence)[22:48, :2]
    assert freed.mean() > 0.15, freed
