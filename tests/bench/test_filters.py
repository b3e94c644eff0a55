"""Filters: Savitzky-Golay exact on quadratics, One-Euro de-jitters, TRAM's filter touches the root only."""
import numpy as np
import pytest

from htd_refine.bench import filters as F
from htd_refine.bench import simulate as sim
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import jitter


@pytest.fixture(scope="module")
def pair():
    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(90, 30.0, np.random.default_rng(2)), 30.0)
    sc = make_scene("static", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(2))
    return body, gt, sim.simulate(gt, sc, sim.tram_like(), np.random.default_rng(2))


@pytest.mark.parametrize("window,order", [(5, 2), (9, 2), (15, 3)])
def test_savgol_preserves_quadratic(window, order):
    t = np.arange(50, dtype=np.float64)[:, None, None]
    x = 0.3 + 0.02 * t - 0.001 * t**2 + np.zeros((1, 4, 3))
    assert np.allclose(F.savgol_joints(x, window, order), x, atol=1e-10)


def test_one_euro_reduces_jitter_of_noisy_constant():
    rng = np.random.default_rng(0)
    x = np.ones((200, 5, 3)) + 0.01 * rng.standard_normal((200, 5, 3))
    y = F.one_euro_joints(x, 30.0, min_cutoff=1.0, beta=0.0)
    assert jitter(y, 30.0) < 0.2 * jitter(x, 30.0)
    assert np.abs(y[50:] - 1).mean() < np.abs(x[50:] - 1).mean()


def test_gaussian_filter_only_touches_root(pair):
    _, _, seq = pair
    out = F.gaussian_traj_filter(seq, 3.0)
    assert np.array_equal(out.global_orient, seq.global_orient) and np.array_equal(out.body_pose, seq.body_pose)
    assert np.array_equal(out.R_w2c, seq.R_w2c)
    assert not np.allclose(out.transl, seq.transl)
    assert np.diff(out.transl, 3, axis=0).std() < 0.5 * np.diff(seq.transl, 3, axis=0).std()


def test_param_filters_handle_quaternion_sign_flips():
    # a rotation through ±π about y: axis-angle jumps, the quaternion filter must not
    T = 40
    ang = np.linspace(np.pi - 0.3, np.pi + 0.3, T)
    rv = np.stack((np.zeros(T), np.where(ang > np.pi, ang - 2 * np.pi, ang), np.zeros(T)), -1)
    out = F.smooth_rotvecs(rv[:, None], lambda q: F._savgol(q, 9, 2))[:, 0]
    Rin, Rout = sim._R(rv), sim._R(out)
    ang_err = np.arccos(np.clip((np.trace(np.transpose(Rin, (0, 2, 1)) @ Rout, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert ang_err.max() < 1e-3


def test_param_filters_return_sequences(pair):
    _, _, seq = pair
    for out in (F.savgol_params(seq, 9, 2), F.one_euro_params(seq, 2.0, 0.5)):
        assert out.body_pose.shape == seq.body_pose.shape and out.transl.dtype == seq.transl.dtype
        assert np.isfinite(out.body_pose).all()


def test_tune_filters_small_grid(pair):
    body, gt, seq = pair
    grids = {
        "gaussian_traj": [{"sigma": 1.0}, {"sigma": 3.0}],
        "savgol_joints": [{"window": 5, "polyorder": 2}, {"window": 11, "polyorder": 2}],
    }
    res = F.tune_filters([(seq, gt)], body=body, grids=grids)
    assert set(res) == set(grids)
    for name, r in res.items():
        assert r["params"] in grids[name] and r["objective"] <= r["raw_objective"]
