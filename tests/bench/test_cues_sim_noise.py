"""The calibrated detector-noise model: ViTPose-L-on-EMDB figures together, slow error, swaps, confidence."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from htd_refine.bench import cues_sim as C
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import accel_2d, pck


@pytest.fixture(scope="module")
def walks():
    body = SkeletonBody(family="smplx")
    out = []
    for s in range(2):
        gt = gt_from_params(body, *synthetic_walk_params(300, 30.0, np.random.default_rng(s)), 30.0)
        for kind in ("static", "moving"):
            sc = make_scene(kind, gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(s))
            out.append((gt, sc))
    return out


def _run(walks, cfg, seed=0):
    res = []
    for k, (gt, sc) in enumerate(walks):
        kp, conf, uv = C.simulate_kp2d(gt.coco17, sc.R_w2c, sc.t_w2c, sc.K, sc.image_size, gt.fps,
                                       np.random.default_rng([seed, k]), cfg)
        res.append((kp, conf, uv))
    return res


def test_meets_vitpose_l_emdb_row_together(walks):
    res = _run(walks, C.Kp2dNoise())
    p10 = np.mean([pck(kp, uv, 10) for kp, _, uv in res])
    p5 = np.mean([pck(kp, uv, 5) for kp, _, uv in res])
    acc = np.mean([accel_2d(kp, uv) for kp, _, uv in res])
    assert p10 == pytest.approx(95.5, abs=1.5) and p5 == pytest.approx(78.8, abs=2.5), (p10, p5)
    assert acc == pytest.approx(4.9, abs=0.8), acc
    # white noise at the same PCK@5 is far too jittery: the reason for the correlated model
    white = _run(walks, replace(C.Kp2dNoise(), inlier_px=2.7, corr_px=0.0))
    assert np.mean([accel_2d(kp, uv) for kp, _, uv in white]) > 1.6 * acc


def test_error_is_slow_and_confidence_tracks_it(walks):
    kp, conf, uv = _run(walks, C.Kp2dNoise())[0]
    e = (kp - uv).astype(np.float64)
    d = np.diff(e, axis=0).reshape(len(e) - 1, -1)
    d = d - d.mean(0)
    ac1 = np.mean(np.sum(d[1:] * d[:-1], 0) / np.sum(d * d, 0))
    assert ac1 > -0.3, ac1  # white noise: -0.5
    err = np.linalg.norm(e, axis=-1)
    assert conf[err > 15].mean() < conf[err < 3].mean() - 0.2


def test_swaps_exchange_left_and_right():
    T = 200
    coco = np.zeros((T, 17, 3))
    coco[..., 0] = np.linspace(-0.5, 0.5, 17)  # every joint at its own x
    coco[..., 2] = 0.0
    R = np.tile(np.eye(3), (T, 1, 1))
    t = np.tile([0.0, 0.0, 3.0], (T, 1))
    K = np.array([[1000.0, 0, 500], [0, 1000, 500], [0, 0, 1]])
    cfg = replace(C.Kp2dNoise(), inlier_px=0.0, corr_px=0.0, outlier_prob=0.0, occlusions_per_s=0.0, swaps_per_s=3.0)
    kp, conf, uv = C.simulate_kp2d(coco, R, t, np.broadcast_to(K, (T, 3, 3)), (1000, 1000), 30.0,
                                   np.random.default_rng(0), cfg)
    moved = np.linalg.norm(kp - uv, axis=-1) > 1
    assert moved.any() and not moved[:, :5].any()  # the face is never swapped here, limbs are
    assert (conf[moved] < conf[~moved].mean()).all()


def test_ar1_noise_has_its_std_and_time_constant_at_any_rate():
    rng = np.random.default_rng(0)
    for fps in (30.0, 60.0):
        x = C.ar1_noise(rng, (20000, 4), 2.0, 0.15, fps)
        assert x.std() == pytest.approx(2.0, rel=0.05)
        lag = int(round(0.15 * fps))  # about one time constant
        r = np.mean(x[lag:] * x[:-lag]) / x.var()
        assert r == pytest.approx(np.exp(-lag / (0.15 * fps)), abs=0.04)
