"""Issue 27, round 6: the post-hoc error model of the shipped cues (cues.error_model) and gate "calibrated"."""
from __future__ import annotations

import numpy as np
import pytest

from htd_refine.cues.error_model import TERMS, error_features, error_weights, fit_error_model, scale, variance

FPS = 30.0


def _motion(T=90, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    X = rng.normal(0, 0.3, (1, 17, 3)) + np.stack((0.5 * np.sin(2 * t), 0.1 * np.cos(3 * t), 4 + 0.3 * t), -1)[:, None]
    V = np.zeros_like(X)
    V[1:] = np.diff(X, axis=0) * FPS
    A = np.zeros_like(X)
    A[1:-1] = (X[2:] - 2 * X[1:-1] + X[:-2]) * FPS**2
    return X, V.astype(np.float32), A.astype(np.float32), rng


def _params(k_incons=0.5, k_mag=0.02):
    return {"c": [1.0 + 0.1 * j for j in range(17)], "k": {"incons": k_incons, "cam": 0.01, "lowconf": 1.0,
                                                           "mag": k_mag, "rough": 0.0},
            "nu": 4.0, "mag_ref": [2.0] * 17}


def test_fit_recovers_the_parameters_of_student_t_errors():
    from scipy.stats import t as student_t

    rng = np.random.default_rng(1)
    N = 30_000
    joint = rng.integers(0, 17, N)
    feats = {"incons": rng.gamma(1.5, 3.0, N), "cam": rng.gamma(1.0, 1.0, N), "lowconf": rng.uniform(0, 0.3, N),
             "mag": rng.gamma(2.0, 3.0, N), "rough": np.full(N, 10.0)}
    p = _params()
    p["k"]["rough"] = 0.0
    s = scale(feats, p, joint)
    err = student_t.rvs(p["nu"], size=(N, 3), random_state=2) * s[:, None]
    fit = fit_error_model(err, joint, feats, terms=("incons", "cam", "mag"))
    assert fit["k"]["incons"] == pytest.approx(0.5, rel=0.2) and fit["k"]["mag"] == pytest.approx(0.02, rel=0.3)
    assert fit["nu"] == pytest.approx(4.0, rel=0.25) and fit["k"]["lowconf"] == 0.0
    assert np.allclose(fit["c"], p["c"], rtol=0.3)


def test_features_and_weights_are_one_where_nothing_is_wrong_and_fall_with_the_evidence():
    X, V, A, rng = _motion()
    T = len(X)
    I3, t0 = np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3))
    f = error_features(V, A, FPS, X, I3, t0, None)
    assert set(f["acc"]) == set(TERMS) and f["acc"]["cam"].max() < 1e-9 and np.nanmax(f["acc"]["incons"]) < 1e-3
    p = _params(k_mag=0.0)
    p["k"]["lowconf"] = 5.0  # above the free band's allowance (0.5 · 2²) at confidence 0.1
    assert np.all(error_weights(f["acc"], p, free=2.0) == 1.0)  # one motion, a still camera: full weight
    bad = A.copy()
    bad[40:44, 3] += 20.0  # the acceleration disagrees with the velocity at one joint
    conf = np.ones((T, 17))
    conf[60, 8] = 0.1  # a keypoint the detector barely sees
    fb = error_features(V, bad, FPS, X, I3, t0, conf)
    w = error_weights(fb["acc"], p, free=2.0)
    assert w[41:43, 3].max() < 0.2 and w[41:43, 2].min() == 1.0 and w[59:62, 8].max() < 1.0
    assert np.all(variance(fb["acc"], p) >= variance(f["acc"], p) - 1e-9)


def test_shipped_parameters_load_and_are_usable():
    from htd_refine.cues.error_model import shipped_params

    p = shipped_params()
    for k in ("vel", "acc"):
        assert len(p[k]["c"]) == 17 and min(p[k]["c"]) > 0 and p[k]["nu"] > 2.0
        assert set(p[k]["k"]) == set(TERMS) and len(p[k]["mag_ref"]) == 17


def test_calibrated_gate_weights_both_cues_and_keeps_a_clean_cue_bit_identical():
    from htd_refine.cues.cues import Cues
    from htd_refine.cues.error_model import shipped_params
    from htd_refine.cues.gate import gate_cues

    X, V, A, _ = _motion()
    T = len(X)
    I3, t0 = np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3))
    good = Cues(fps=FPS, vel=V, acc=A)
    same = gate_cues(good, "calibrated", X, I3, t0, FPS)
    assert same.acc_conf is None and same.vel_conf is None and np.array_equal(same.acc, good.acc)
    bad = A.copy()
    bad[30:45, 4:10] += 25.0
    c = gate_cues(Cues(fps=FPS, vel=V, acc=bad), "calibrated", X, I3, t0, FPS)
    assert c.acc_conf[32:43, 4:10].max() < 0.3 and c.acc_conf[32:43, 0].min() > 0.9
    assert c.vel_conf is not None and c.vel_conf[32:43, 4:10].mean() < c.vel_conf[32:43, :4].mean()
    p = shipped_params()
    f = error_features(V, bad, FPS, X, I3, t0, None)
    assert np.allclose(c.acc_conf[1:-1], error_weights(f["acc"], p["acc"], 2.0)[1:-1])  # edges: no cue there
    alone = gate_cues(Cues(fps=FPS, vel=V, acc=bad), "calibrated", X, I3, t0, FPS, camera_aware=True)
    assert alone.acc_conf is None and alone.vel_conf is None


def test_calibrated_gate_leaves_the_real_gvhmr_demo_cues_bit_identical():
    """The real demos' cues are clean (mean weights 0.99+): the snap keeps them exactly as "consistent" gives them,
    so `refine --cue-gate calibrated` on them is today's output."""
    from htd_refine.data import data_dir

    demo = data_dir() / "hmr_outputs" / "gvhmr_demo1" / "hmr4d_results.pt"
    if not demo.is_file():
        from tests.helpers.data_skips import needs

        pytest.skip(needs("hmr_outputs/gvhmr_demo1/hmr4d_results.pt", what="the real GVHMR output"))
    from htd_refine.cues.predict import predict_cues
    from htd_refine.io.readers import read_input
    from htd_refine.optim.camera import policy_camera

    seq = read_input(demo)
    cam = policy_camera(seq, "auto")
    a, b = (predict_cues(seq, camera=cam, gate=g) for g in ("consistent", "calibrated"))
    info = b.meta["gate"]
    assert 0.98 <= info["acc_error_weight_mean"] < 1.0 and 0.98 <= info["vel_error_weight_mean"] < 1.0
    assert b.vel_conf is None and b.acc_conf is None and a.acc_conf is None
    assert np.array_equal(a.vel, b.vel) and np.array_equal(a.acc, b.acc)
