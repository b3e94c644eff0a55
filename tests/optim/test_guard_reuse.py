"""The guard runs the body once per motion it judges (issue 22): its pose change reuses the camera-space COCO-17
joints that the input's and the result's figures computed, with the same value as computed afresh."""
import numpy as np
import pytest

import htd_refine.optim.guard as guard
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim import RefineConfig, refine
from tests.helpers.walks import exact_cues, make_walk


@pytest.fixture(scope="module")
def body():
    return SkeletonBody("smpl")


def _counting(monkeypatch):
    calls = []
    real = guard._coco_cam

    def counted(body, seq):
        calls.append(seq)
        return real(body, seq)

    monkeypatch.setattr(guard, "_coco_cam", counted)
    return calls


def test_pose_change_reuses_the_figures_joints(body, monkeypatch):
    seq = make_walk(60, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, make_walk(60))
    calls = _counting(monkeypatch)
    res = refine(seq, body, cues, RefineConfig(progress=False))
    assert res.guard["status"] == "ok"
    assert len(calls) == 2 and calls[0] is seq and calls[1] is res.sequence  # input once, result once
    fig = res.guard["attempts"][0]["figures"]
    assert fig["pose_change_m"] == guard.pose_change(seq, res.sequence, body)  # the same float, bit for bit
    assert res.guard["input"] == guard.figures(seq, body, cues)


def test_judge_without_the_input_joints_computes_them(body):
    seq = make_walk(40, pose_noise=0.03)
    cues = exact_cues(body, make_walk(40))
    res = refine(seq, body, cues, RefineConfig(progress=False, guard=False))
    before, coco = guard._figures(seq, body, cues)
    with_joints, _ = guard._judge(seq, before, res, body, cues, coco)
    without, _ = guard._judge(seq, before, res, body, cues)
    assert with_joints == without and np.isfinite(with_joints["pose_change_m"])


def test_non_finite_input_keeps_its_figures(body):
    seq = make_walk(20)
    bp = np.asarray(seq.body_pose).copy()
    bp[3, 0] = np.nan
    bad = seq.replace(body_pose=bp)
    fig, coco = guard._figures(bad, body, None)
    assert fig == {"finite": False} and coco is None
