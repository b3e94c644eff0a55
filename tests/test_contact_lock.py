"""Contact locks of the post-processing: the saturating lock gain (default 1.3) and the run lock
(``PostprocConfig(lock="run")``: hysteresis runs pinned at their median)."""
import numpy as np
import pytest

from htd_refine.optim import RefineConfig, refine
from htd_refine.optim.postproc import PostprocConfig, contact_runs, run_targets

from test_optim_postproc import posed, sliding_foot_case
from test_optim_refine import exact_cues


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
    res = refine(seq, body, cues, RefineConfig(iters=0, postproc=True, scale_calibration=False, progress=False,
                                               postproc_config=ppc))
    _, c = posed(body, res.sequence)
    ank = c[a:b, 15]  # left ankle over the drifting stretch
    return float(np.linalg.norm(ank - np.median(ank, 0), axis=-1).max() * 1000)


def test_run_lock_plants_a_slowly_drifting_foot():
    body, seq, _ = sliding_foot_case()  # left ankle slides 1.2 mm/frame (0.036 m/s < ξ_v)
    cues = exact_cues(body, seq)
    run = _spread_mm(body, seq, cues, PostprocConfig(lock="run"))
    rec = _spread_mm(body, seq, cues, PostprocConfig(lock="recursive"))
    # measured: 1.1 mm with the run lock; the forward lock follows the steady drift (48 mm)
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
    g1 = _spread_mm(body, seq, cues, PostprocConfig(lock_gain=1.0))
    default = _spread_mm(body, seq, cues, PostprocConfig())
    assert PostprocConfig().lock_gain == pytest.approx(1.3)
    assert default < 0.5 * g1, (default, g1)
