"""Simulated cues: PCE targets are hit, 2D noise is detector-like, outputs are Cues."""
import numpy as np
import pytest

from htd_refine.bench import cues_sim as C
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import pck


@pytest.mark.parametrize("which", ["emdb", "rich"])
@pytest.mark.parametrize("target", ["vel", "acc"])
def test_mixture_fit_reproduces_targets(which, target):
    t = C.PCE_TARGETS[which][target]
    params = C.fit_mixture_to_pce(t)
    assert np.allclose(C.mixture_pce(params), np.minimum(t, 99.999), atol=0.05)


@pytest.fixture(scope="module")
def cues():
    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(300, 30.0, np.random.default_rng(4)), 30.0)
    sc = make_scene("moving", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(4))
    return gt, sc, C.simulate_cues(gt, sc, np.random.default_rng(4))


def test_empirical_pce_near_targets(cues):
    gt, sc, (c, truth) = cues
    c = c if isinstance(c, dict) else vars(c)
    for key in ("vel", "acc"):
        got = C.pce(c[key], truth[f"{key}_gt"], *truth[f"{key}_range"])
        want = C.PCE_TARGETS["emdb"][key]
        for tau, w in zip(C.TAUS, want):
            assert got[tau] == pytest.approx(w, abs=1.5), (key, tau, got)


def test_kp2d_detector_like(cues):
    gt, sc, (c, truth) = cues
    c = c if isinstance(c, dict) else vars(c)
    kp, conf = c["kp2d"], c["kp2d_conf"]
    assert kp.shape == (300, 17, 2) and conf.shape == (300, 17)
    assert 90 < pck(kp, truth["kp2d_gt"], 10) < 99 and 70 < pck(kp, truth["kp2d_gt"], 5) < 88
    err = np.linalg.norm(kp - truth["kp2d_gt"], axis=-1)
    assert conf[err > 20].mean() < conf[err < 3].mean() - 0.2  # confidence tracks error
    assert ((conf >= 0) & (conf <= 1)).all()


def test_cues_type_and_invalid_frames(cues):
    gt, sc, (c, truth) = cues
    d = c if isinstance(c, dict) else vars(c)
    invalid = lambda x: (np.isnan(x) | (x == 0)).all()  # noqa: E731  (Cues.validate zeroes them)
    assert invalid(d["vel"][0]) and invalid(d["acc"][[0, -1]])
    assert np.isfinite(d["vel"][1:]).all()
    try:
        from htd_refine.cues.cues import Cues
    except ImportError:
        pytest.skip("htd_refine.cues.cues not present: a dict is returned")
    assert isinstance(c, Cues)


def test_deterministic():
    body = SkeletonBody(family="smplx")
    gt = gt_from_params(body, *synthetic_walk_params(40, 30.0, np.random.default_rng(0)), 30.0)
    sc = make_scene("static", gt.joints[:, 0], gt.coco17, gt.fps, np.random.default_rng(0))
    a, _ = C.simulate_cues(gt, sc, np.random.default_rng(9))
    b, _ = C.simulate_cues(gt, sc, np.random.default_rng(9))
    a, b = (x if isinstance(x, dict) else vars(x) for x in (a, b))
    for k in ("kp2d", "kp2d_conf"):
        assert np.array_equal(a[k], b[k])
    assert np.array_equal(a["vel"], b["vel"], equal_nan=True)
