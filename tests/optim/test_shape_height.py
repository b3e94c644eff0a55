"""A user-given standing height (htd_refine.optim.shape_height): it fixes the stature, the keypoints the rest."""
import math

import numpy as np
import pytest
import torch

from htd_refine.conventions import SMPL_PARENTS
from htd_refine.core.stature import HEIGHT_RANGE_M, check_height
from htd_refine.optim.shape import estimate_shape, shape_for_input
from htd_refine.optim.shape_height import betas_for_height, standing_height
from tests.helpers.shape_walk import floor_walk, too_far

T = 90


def _bones(body, betas):
    J = body.rest_joints(None if betas is None else torch.as_tensor(betas)).double().numpy()
    return np.array([np.linalg.norm(J[i] - J[SMPL_PARENTS[i]]) for i in range(1, 24)])


@pytest.fixture(scope="module")
def walk():
    return floor_walk(T)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 0.0, -1.7, 0.9, 2.6, "tall"])
def test_implausible_heights_are_refused_naming_the_range(bad):
    with pytest.raises(ValueError) as e:
        check_height(bad, "--height")
    msg = str(e.value)
    assert msg.startswith("--height") and (f"[{HEIGHT_RANGE_M[0]}, {HEIGHT_RANGE_M[1]}]" in msg or "metres" in msg), msg


def test_the_stature_is_set_to_the_height():
    from htd_refine.body import SkeletonBody

    body = SkeletonBody("smpl")
    h0 = standing_height(body)
    assert 1.5 < h0 < 1.9  # the mean adult
    for h in (1.3, 1.62, 1.95, 2.2):
        b = betas_for_height(body, h)
        assert abs(standing_height(body, b) - h) < 1e-3 and (b[1:] == 0).all()
        assert math.copysign(1, b[0]) == math.copysign(1, h - h0)


def test_a_given_height_fixes_the_size_a_too_far_init_would_mislead(walk):
    """5 % too far: the 2D estimate takes the subject 5 % larger; with the true height the bones are within 1 %
    and the depth error is measured instead; the record carries the height."""
    seq, body, b_true = walk
    far = too_far(seq, body, 1.05)
    L = _bones(body, b_true)
    h = standing_height(body, b_true)
    est2d = estimate_shape(far, body)
    est = estimate_shape(far, body, height=h)
    err2d = float(np.abs(_bones(body, est2d.betas) / L - 1).mean())
    err = float(np.abs(_bones(body, est.betas) / L - 1).mean())
    assert err < 0.01 < 0.03 < err2d, (err, err2d)
    assert abs(standing_height(body, est.betas) - h) < 1e-3
    assert abs(est.depth_factor - 1.05) < 0.02 and "given height" in est.reason, est
    d = est.as_dict()
    assert d["height_m"] == pytest.approx(h) and "depth_factor" in d
    assert "height_m" not in est2d.as_dict()


def test_shape_for_input_with_a_height_records_it_even_without_keypoints(walk):
    """Without keypoints the other directions stay at the mean; the height still sets the stature; the line and
    ``meta['shape']`` say so. With no height, a sequence without betas is left alone (as before)."""
    seq, body, _ = walk
    bare = seq.replace(kp2d=None, kp2d_conf=None)
    assert shape_for_input(bare, body) == (bare, None)
    out, msg = shape_for_input(bare, body, height=1.80)
    assert abs(standing_height(body, out.betas) - 1.80) < 1e-3 and (out.betas[1:] == 0).all()
    assert msg.startswith("shape: stature fixed to the given height 1.800 m") and "at the mean" in msg, msg
    assert out.meta["shape"]["height_m"] == 1.80 and out.meta["shape"]["from"].startswith("stature from the given")
