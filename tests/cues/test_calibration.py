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
