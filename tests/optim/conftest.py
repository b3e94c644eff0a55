"""Shared fixtures of the optim tests."""
import numpy as np
import pytest

from htd_refine.bench.cues_sim import simulate_cues
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import make_scene
from htd_refine.bench.simulate import MODELS, simulate
from htd_refine.body.skeleton import SkeletonBody

T = 150  # frames of the SLAM scene


@pytest.fixture(scope="module")
def slam_setup():
    body = SkeletonBody("smplx")
    gt = gt_from_params(body, *synthetic_walk_params(T, 30.0, np.random.default_rng(0)), fps=30.0)
    scene = make_scene("moving", gt.joints[:, 0], gt.coco17, 30.0, np.random.default_rng(10))
    base = simulate(gt, scene, MODELS["tram"](), np.random.default_rng(20), body=body)
    cues, _ = simulate_cues(gt, scene, np.random.default_rng(30))
    return body, gt, scene, base, cues


@pytest.fixture
def speeds(monkeypatch):
    """The planted feet's world speed read from the fake result's ``speed`` (the scale checks' unit tests), and the two
    runs' path disagreement from the alternative's ``path_pct`` (0 without one)."""
    import htd_refine.optim.guard_uncertain as gu
    import htd_refine.optim.scale_skate as sk

    monkeypatch.setattr(sk, "sequence_feet_speed", lambda body, seq: seq.speed)
    monkeypatch.setattr(gu, "path_disagreement_pct", lambda body, a, b: getattr(b, "path_pct", 0.0))
