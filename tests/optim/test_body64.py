"""optim.body64.as_float64_body: one float64 copy per body, equal to a fresh copy, made again after a change."""
import copy

import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim.body64 import as_float64_body


def _pose(body, T=3):
    g = torch.Generator().manual_seed(0)
    D = 3 * (len(body.parents) - 1)
    f = lambda *s: (0.2 * torch.randn(*s, generator=g)).to(torch.float64)  # noqa: E731
    return body(f(T, 3), f(T, D), f(T, 3)).joints


def test_the_copy_is_made_once_and_equals_a_fresh_one():
    body = SkeletonBody("smpl")
    a, b = as_float64_body(body), as_float64_body(body)
    assert a is b and a is not body and a.dtype == torch.float64 and body.dtype == torch.float32
    fresh = copy.deepcopy(body).to(dtype=torch.float64)
    for (k, t), (k2, t2) in zip(a.state_dict().items(), fresh.state_dict().items()):
        assert k == k2 and torch.equal(t, t2)
    assert torch.equal(_pose(a), _pose(fresh))


def test_a_changed_body_gets_a_new_copy():
    body = SkeletonBody("smpl")
    a = as_float64_body(body)
    t = next(iter(body.state_dict(keep_vars=True).values()))
    with torch.no_grad():
        t.add_(0.01)  # in place: the version counter moves
    b = as_float64_body(body)
    assert b is not a
    assert torch.equal(next(iter(b.state_dict().values())), t.detach().to(torch.float64))


def test_a_float64_body_is_returned_as_is():
    body = SkeletonBody("smpl").to(dtype=torch.float64)
    assert as_float64_body(body) is body
