"""Contact locks of the post-processing: the saturating lock gain (default 1.4 across the camera
ray and along it; along it the feet's ξ is 0.3 m/s, ``depth_xi_v``) and the run lock
(``PostprocConfig(lock="run")``: hysteresis runs pinned at their median)."""
import numpy as np
import pytest

from htd_refine.optim import RefineConfig, ScaleConfig, SolverConfig, refine
from htd_refine.optim.postproc import PostprocConfig, contact_runs, run_targets, split_targets
from tests.helpers.postproc import posed, sliding_foot_case
from tests.helpers.walks import exact_cues

#: the per-frame detector of one ξ before issue 21's round 2 (no speed low-pass, no depth ξ, no hold limit)
PER_FRAME = dict(speed_sigma=0.0, depth_xi_v=None, depth_hold_max=None)


def test_contact_runs_hysteresis():
    xi = 0.1
    v = np.array([0.2, 0.04, 0.08, 0.09, 0.03, 0.2, 0.07, 0.01, 0.02, 0.06, 0.2, 0.01, 0.01, 0.2])[:, None]
    runs = contact_runs(v, xi, enter=0.5, min_frames=3)[:, 0]
    # 0.08/0.09 (between the thresholds) neither start nor end a run; 0.07 alone does not start one;
    # the two-frame run at the end is too short
    assert runs.tolist() == [False, True, True, True, True, False, False, True, True, True, False, False, False, False]
    assert not contact_runs(np.full((10, 1), 0.07), xi).any()  # never slow enough to enter


def test_run_targets_plant_at_the_median_and_blend():
    T = 40
    pts = np.zeros((T, 1, 3))
    pts[:, 0, 0] = 0.001 * np.arange(T)  # a foot drifting 1 mm/frame
    runs = np.zeros((T, 1), bool)
    runs[5:35] = True
    tg, w = run_targets(pts, runs, blend=3)
    M = np.median(pts[5:35, 0], axis=0)
    np.testing.assert_allclose(tg[8:32, 0], np.repeat(M[None], 24, 0))  # planted inside the run
    np.testing.assert_allclose(tg[:5], pts[:5])
    np.testing.assert_allclose(tg[35:], pts[35:])  # free outside
    assert w[5, 0] == pytest.approx(0.25) and w[34, 0] == pytest.approx(0.25) and w[20, 0] == 1.0 and w[0, 0] == 0.0
    tg_half, _ = run_targets(pts, runs, blend=3, strength=0.5)
    np.testing.assert_allclose(tg_half[20, 0], 0.5 * (pts[20, 0] + M))


def _spread_mm(body, seq, cues, ppc, a=10, b=91):
    res = refine(seq, body, cues, RefineConfig(solver=SolverConfig(iters=0), postproc=True,
                                               scale=ScaleConfig(calibration=False), progress=False,
                                               postproc_config=ppc))
    _, c = posed(body, res.sequence)
    ank = c[a:b, 15]  # left ankle over the drifting stretch
    return float(np.linalg.norm(ank - np.median(ank, 0), axis=-1).max() * 1000)


def test_run_lock_plants_a_slowly_drifting_foot():
    body, seq, _ = sliding_foot_case()  # left ankle slides 1.2 mm/frame (0.036 m/s < ξ_v)
    cues = exact_cues(body, seq)
    run = _spread_mm(body, seq, cues, PostprocConfig(lock="run"))
    # the paper's forward lock alone (ground=None: no ground contacts, issue 21)
    rec = _spread_mm(body, seq, cues,
                     PostprocConfig(lock="recursive", lock_gain=1.0, depth_gain=None, ground=None, **PER_FRAME))
    # measured: 1.1 mm with the run lock; the paper's forward lock follows the steady drift (48 mm)
    assert run < 5.0, run
    assert rec > 30.0, rec
    with pytest.raises(ValueError, match="contact lock"):
        _spread_mm(body, seq, cues, PostprocConfig(lock="sticky"))


def test_lock_gain_holds_a_slow_drift_the_paper_lock_follows():
    body, seq, _ = sliding_foot_case()
    pose = seq.body_pose.reshape(seq.num_frames, 23, 3).copy()
    pose[:, 0, 2] = np.linspace(0.0, 0.05, seq.num_frames)  # ≈ 0.4 mm/frame = 0.012 m/s
    seq = seq.replace(body_pose=pose.reshape(seq.num_frames, 69))
    cues = exact_cues(body, seq)
    g1 = _spread_mm(body, seq, cues, PostprocConfig(lock_gain=1.0, depth_gain=None, ground=None, **PER_FRAME))
    default = _spread_mm(body, seq, cues, PostprocConfig())
    assert PostprocConfig().lock_gain == pytest.approx(1.4) and PostprocConfig().depth_gain == pytest.approx(1.4)
    assert default < 0.5 * g1, (default, g1)


def test_split_targets_take_depth_and_lateral_from_their_locks():
    P = np.array([[[0.0, 0.0, 5.0], [3.0, 0.0, 4.0]]])
    centers = np.zeros((1, 3))
    lateral = P + np.array([1.0, 0.0, 1.0])
    depth = P + np.array([2.0, 0.0, 3.0])
    out = split_targets(P, lateral, depth, centers)
    np.testing.assert_allclose(out[0, 0], [1.0, 0.0, 8.0])  # ray = z: x from the lateral lock, z from the depth one
    ray = P[0, 1] / 5.0
    along = ray * np.dot(depth[0, 1] - P[0, 1], ray)
    dl = lateral[0, 1] - P[0, 1]
    np.testing.assert_allclose(out[0, 1], P[0, 1] + along + dl - ray * np.dot(dl, ray))
    np.testing.assert_allclose(split_targets(P, depth, depth, centers), depth)  # one lock: unchanged


def _ray_drift_mm(body, seq, cues, ppc, a=10, b=91):
    res = refine(seq, body, cues, RefineConfig(solver=SolverConfig(iters=0), postproc=True,
                                               scale=ScaleConfig(calibration=False), progress=False,
                                               postproc_config=ppc))
    _, c = posed(body, res.sequence)
    C = -np.einsum("tji,tj->ti", seq.R_w2c.astype(np.float64), seq.t_w2c.astype(np.float64))
    ank = c[a:b, 15].astype(np.float64)
    ray = ank - C[a:b]
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    d = ank - ank[0]
    along = (d * ray).sum(-1)
    across = np.linalg.norm(d - along[:, None] * ray, axis=-1)
    return abs(along[-1]) * 1000, across[-1] * 1000


def test_depth_gain_holds_the_foot_along_the_camera_ray_only():
    body, seq, _ = sliding_foot_case()  # 0.036 m/s: p = 0.64 at gain 1, 1 at gain 3
    cues = exact_cues(body, seq)
    # the split lock alone (ground=None): with the ground on, the split target of this abducting foot goes up to
    # 5 cm under the fitted floor and the no-penetration clamp lifts it (along / across 23.9 / 18.1 mm; issue 21)
    iso = _ray_drift_mm(body, seq, cues, PostprocConfig(lock_gain=1.0, depth_gain=None, ground=None, **PER_FRAME))
    split = _ray_drift_mm(body, seq, cues, PostprocConfig(lock_gain=1.0, depth_gain=3.0, ground=None, **PER_FRAME))
    same = _ray_drift_mm(body, seq, cues, PostprocConfig(lock_gain=1.0, depth_gain=1.0, ground=None, **PER_FRAME))
    # measured (along / across the ray, mm over 80 frames): 83.6 / 47.2 isotropic, 1.6 / 46.7 split
    assert iso[0] > 40.0 and split[0] < 0.1 * iso[0], (iso, split)
    assert split[1] == pytest.approx(iso[1], rel=0.1)  # across the ray: as the lateral lock says
    assert same == pytest.approx(iso)  # depth_gain = lock_gain is the isotropic lock
