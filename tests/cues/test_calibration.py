"""Issue 27: post-hoc calibration of PVA-Net's uncertainty (cues.calibration; fast, synthetic errors)."""
from __future__ import annotations

import numpy as np

from htd_refine.cues.calibration import (
    MIN_CUE_CONF,
    calibrated_conf,
    calibrated_scale,
    fit_calibration,
    t_quantile,
)


def _draw(n=60_000, seed=0):
    """Errors whose scale grows with the head's std *and* with a camera-induced share the head ignores."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.05, 0.3, n)
    d = rng.exponential(0.5, n)
    true_scale = np.sqrt(0.6 * s**2 + 0.2 * d**2 + 0.01)
    return rng.standard_t(4.0, n) * true_scale, s, d


def test_fit_recovers_the_error_model_and_its_quantiles_match_on_fresh_draws():
    e, s, d = _draw()
    p = fit_calibration(e, s, d)
    assert abs(p["a"] - 0.6) < 0.1 and abs(p["b"] - 0.2) < 0.04 and abs(p["c"] - 0.01) < 0.005
    assert 3.0 < p["nu"] < 5.5
    e2, s2, d2 = _draw(seed=1)  # held out
    z = np.abs(e2) / calibrated_scale(s2, d2, p)
    for q in (0.5, 0.9, 0.99):
        assert abs(np.mean(z <= t_quantile(q, p["nu"])) - q) < 0.01
    # the raw Gaussian heads are over-confident on the same draws (what the calibration is for)
    assert np.mean(np.abs(e2) <= 1.645 * s2) < 0.8


def test_calibrated_conf_is_one_at_the_reference_and_lower_under_shake():
    p = {"a": 1.0, "b": 0.5, "c": 0.0, "nu": 4.0}
    std = np.full((10, 17, 3), 0.1)
    var = 0.01 * 4.0 / 2.0
    p["ref"] = [var] * 17
    c0 = calibrated_conf(std, None, p)
    assert np.allclose(c0, 1.0)
    shake = np.zeros((10, 17, 3))
    shake[5] = 1.0
    c = calibrated_conf(std, shake, p)
    assert np.allclose(c[np.arange(10) != 5], 1.0) and (c[5] < 0.05 + 1e-6).all() and c.min() >= MIN_CUE_CONF


def test_rotation_rate_term_covers_fast_turning_cameras_that_the_share_misses():
    """Round 3: errors that grow with the camera's rotation rate (ω × the init's depth error), regime-independent:
    the fit recovers ``e``; without it the fast-turning joint-frames are under-covered, with it they are not."""
    rng = np.random.default_rng(2)
    n = 60_000
    s, d = rng.uniform(0.05, 0.3, n), rng.exponential(0.3, n)
    r = rng.exponential(1.0, n)  # |ω| rad/s
    e = rng.standard_t(4.0, n) * np.sqrt(0.6 * s**2 + 0.1 * d**2 + 0.01 + 0.04 * r**2)
    p = fit_calibration(e, s, d, rate=r)
    p0 = fit_calibration(e, s, d)
    assert abs(p["e"] - 0.04) < 0.01 and "e" not in p0
    fast = r > np.quantile(r, 0.9)
    q = 0.9

    def cover(pp, rate):
        z = np.abs(e[fast]) / calibrated_scale(s[fast][:, None], d[fast][:, None], pp, rate)[:, 0]
        return np.mean(z <= t_quantile(q, pp["nu"]))

    assert cover(p0, None) < q - 0.05 and abs(cover(p, r[fast]) - q) < 0.03


def test_camera_rotation_rates_of_a_steady_pan():
    from scipy.spatial.transform import Rotation

    from htd_refine.cues.calibration import camera_rotation_rates

    fps, w = 30.0, 0.5  # rad/s about y
    R = Rotation.from_rotvec(np.outer(np.arange(20) * w / fps, [0, 1, 0])).as_matrix()
    om, al = camera_rotation_rates(R, fps)
    assert np.allclose(om, w, atol=1e-9) and np.allclose(al, 0.0, atol=1e-6)
    assert camera_rotation_rates(np.tile(np.eye(3), (5, 1, 1)), fps)[0].max() == 0.0
