"""Issue 27: the camera regimes of bench.scenes (fast; no ../shared)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from htd_refine.bench.scenes import CAMERA_REGIMES, HELD_OUT_REGIMES, TRAIN_REGIMES, make_scene

FPS = 30.0


def _walk(T=90):
    t = np.arange(T) / FPS
    pel = np.stack([0.8 * t, 0.95 + 0.02 * np.sin(6 * t), 0.3 * t], -1)
    pts = pel[:, None] + np.random.default_rng(0).normal(0, 0.3, (1, 17, 3))
    return pel, pts

def _angular_speed(R):
    dR = np.einsum("tij,tkj->tik", R[1:], R[:-1])
    return np.linalg.norm(Rotation.from_matrix(dR).as_rotvec(), axis=-1) * FPS

def test_historic_scenes_are_unchanged():
    """``static`` / ``moving`` (the default benchmark) give exactly the cameras of before issue 27
    (fingerprint taken with the scenes module of commit e2d4365 on this input and seed)."""
    pel, pts = _walk()
    s = make_scene("static", pel, pts, FPS, np.random.default_rng(11))
    m = make_scene("moving", pel, pts, FPS, np.random.default_rng(11))
    assert (s.kind, m.kind) == ("static", "moving")
    assert float(s.R_w2c.sum()) == pytest.approx(4.323030382956672, abs=1e-12)
    assert float(s.t_w2c.sum()) == pytest.approx(468.0086957121813, abs=1e-10)
    assert float(m.R_w2c.sum()) == pytest.approx(-94.82569423497435, abs=1e-12)
    assert float(m.t_w2c.sum()) == pytest.approx(332.3477900661493, abs=1e-10)

def test_regimes_are_deterministic_visible_and_ordered_by_shake():
    pel, pts = _walk()
    assert set(TRAIN_REGIMES) & set(HELD_OUT_REGIMES) == set()
    from htd_refine.bench.scenes import in_view_fraction

    speed = {}
    for r in CAMERA_REGIMES:
        a = make_scene(r, pel, pts, FPS, np.random.default_rng(3))
        b = make_scene(r, pel, pts, FPS, np.random.default_rng(3))
        assert a.kind == r and np.array_equal(a.R_w2c, b.R_w2c) and np.array_equal(a.t_w2c, b.t_w2c)
        assert in_view_fraction(pts, a) >= 0.85, r
        R = a.R_w2c
        assert np.allclose(np.einsum("tij,tkj->tik", R, R), np.eye(3), atol=1e-9)
        # high-frequency angular speed (shake): second difference of the rotation vectors about the mean
        speed[r] = float(
            np.median(
                [
                    np.median(_angular_speed(make_scene(r, pel, pts, FPS, np.random.default_rng(k)).R_w2c))
                    for k in range(4)
                ]
            )
        )
    assert speed["tripod"] == 0.0
    assert speed["handheld_strong"] > speed["handheld_gentle"] > 0
    with pytest.raises(ValueError, match="unknown scene kind"):
        make_scene("shaky", pel, pts, FPS, np.random.default_rng(0))
