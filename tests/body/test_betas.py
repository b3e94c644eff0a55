"""The one rule for when a sequence's betas apply to a body (``body.betas``), issue 23."""
from __future__ import annotations

import numpy as np
import torch

from htd_refine.body import SkeletonBody, betas_apply, default_body, rest_pelvis


def test_betas_apply_counts_coefficients_against_the_shape_space():
    body = SkeletonBody("smpl")  # the open body: 6 shape coefficients
    assert body.num_betas == 6
    assert not betas_apply(body, None)
    assert betas_apply(body, np.zeros(6)) and betas_apply(body, np.zeros(3))
    assert betas_apply(body, torch.zeros(6))
    assert not betas_apply(body, np.zeros(10))  # SMPL's 10 betas belong to another model
    assert not betas_apply(body, torch.zeros(10))
    # HMR betas (readers, writers) are never the open body's own coefficients
    assert not betas_apply(body, np.zeros(6), open_shape_space=False)


def test_rest_pelvis_uses_betas_only_where_the_rule_allows():
    body = SkeletonBody("smpl")
    mean = rest_pelvis(body)
    assert mean.shape == (3,) and mean.dtype == np.float64
    np.testing.assert_allclose(mean, body.rest_pelvis().double().numpy(), atol=0)
    # 6 coefficients fit the open body's space, but an HMR file's betas are not its coefficients: the mean pelvis
    np.testing.assert_array_equal(rest_pelvis(body, np.full(6, 2.0)), mean)
    np.testing.assert_array_equal(rest_pelvis(body, np.full(10, 2.0)), mean)


def test_default_body_is_the_given_one_or_the_open_skeleton():
    b = SkeletonBody("smplx")
    assert default_body("smpl", b) is b
    d = default_body("smplh")
    assert isinstance(d, SkeletonBody) and d.family == "smplh"
