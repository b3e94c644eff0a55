"""Feet and ground metrics (htd_refine.metrics.feet): one test per metric, on motions whose answer is known."""
import numpy as np
import pytest

from htd_refine.metrics.feet import (
    Ground,
    amplitude_kept,
    contact_height,
    feet_metrics,
    fit_ground,
    floating,
    ground_penetration,
    parse_ground,
    planted_feet,
    pops,
    skating_ratio,
)
from tests.helpers.feet import walk

FPS = 30.0


def test_fit_ground_level_and_tilted_and_outliers():
    g = fit_ground(walk(ground=-0.93))
    assert abs(g.height + 0.93) < 0.002 and g.tilt_deg() < 0.5 and g.method == "plane fit to planted feet"
    f = walk(ground=0.0, tilt=5.0)
    g = fit_ground(f)
    assert abs(g.tilt_deg() - 5.0) < 0.5
    assert np.abs(g.heights(f[planted_feet(f, FPS, up=g.normal)[:, 0], 0])).max() < 0.01
    f = walk()
    f[100:110, 0, 1] -= 0.3  # ten frames of one point far below: a robust fit ignores them
    assert abs(fit_ground(f).height) < 0.003


def test_fit_ground_no_contact_fallback_and_bad_input():
    T = 60
    f = np.zeros((T, 4, 3))
    f[..., 1] = 0.5 + 2.0 * np.arange(T)[:, None] / FPS  # flying up at 2 m/s: nothing planted
    g = fit_ground(f)
    assert g.method.startswith("lowest foot points") and abs(g.height - np.percentile(f[..., 1], 1)) < 1e-9
    f[3, 1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fit_ground(f)
    with pytest.raises(ValueError, match="finite"):
        Ground(float("nan"))
    assert parse_ground("none") is None and parse_ground("auto") == "auto" and parse_ground("y=-0.5").height == -0.5
    for bad in ("y=nan", "y=abc", "floor"):
        with pytest.raises(ValueError, match="--ground"):
            parse_ground(bad)


def test_ground_penetration_frequency_and_depth():
    f = walk()
    assert ground_penetration(f, 0.0, threshold=0.01) == (0.0, pytest.approx(0.0, abs=1.0))
    f[:60, :, 1] -= 0.03  # the first quarter 3 cm under
    freq, depth = ground_penetration(f, 0.0)
    assert freq == pytest.approx(25.0) and depth == pytest.approx(30.0 / 4, abs=0.5)


def test_floating_and_contact_height():
    f = walk()
    pl = planted_feet(f, FPS)
    assert pl.mean() > 0.4
    assert floating(f, 0.0, pl) == 0.0 and contact_height(f, 0.0, pl) < 1.0
    g = f.copy()
    g[..., 1] += 0.04  # the whole motion 4 cm up: every planted foot floats
    assert floating(g, 0.0, pl) == 100.0 and contact_height(g, 0.0, pl) == pytest.approx(40.0, abs=1.0)
    assert floating(g, 0.0, pl, threshold=0.05) == 0.0


def test_skating_ratio():
    f = walk()
    assert skating_ratio(f, 0.0) == 0.0  # swinging feet are high, planted ones still
    g = f.copy()
    g[:, :, 0] += np.arange(len(f))[:, None] * (1.0 / FPS)  # everything slides at 1 m/s
    r = skating_ratio(g, 0.0)
    assert r > 90.0
    assert skating_ratio(g, 0.0, speed=1.5) == 0.0


def test_pops():
    f = walk()
    assert pops(f, f) == 0.0
    g = f.copy()
    t0 = 15  # the left toe is planted here; make it jump 2 cm in one frame and back two frames later
    assert planted_feet(f, FPS)[t0, 0]
    g[t0:t0 + 2, 0, 0] += 0.02
    per = pops(g, f, per_frame=True)
    assert per[t0 - 1] == 1 and per[t0 + 1] == 1 and per.sum() == 2
    assert pops(g, f) == pytest.approx(2 / (len(f) - 1) * 1000)


def test_amplitude_kept():
    T = 200
    t = np.arange(T) / FPS
    j = np.zeros((T, 3, 3))
    j[:, 1, 0] = 0.3 * np.sin(2 * np.pi * t)  # a joint swinging 0.6 m peak to peak at 1 Hz
    j[:, 2, 1] = 0.1 * np.sin(2 * np.pi * t)
    half = j.copy()
    half[:, 1] *= 0.5
    k = amplitude_kept(half, j, FPS)
    assert k["rom"][1] == pytest.approx(50.0, abs=0.5) and k["peak_speed"][1] == pytest.approx(50.0, abs=1.0)
    assert k["rom"][2] == pytest.approx(100.0) and np.isnan(k["rom"][0])


def test_feet_metrics_clean_and_pooling_keys():
    f = walk()
    m = feet_metrics(f, f, fit_ground(f), FPS)
    assert m["pen_freq"] == 0.0 and m["pops"] == 0.0 and m["skate_ratio"] == 0.0 and m["contact_height"] < 2.0
    pf = feet_metrics(f, f, 0.0, FPS, per_frame=True)
    assert set(pf) == set(m)
