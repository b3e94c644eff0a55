"""The band products by groups of rows (optim/band_sparse.py) against the dense ones of optim/banded.py."""
import pytest
import torch

from htd_refine.body import SkeletonBody
from htd_refine.optim import banded
from htd_refine.optim.band_sparse import groups_for, row_groups
from htd_refine.optim.ik_gn import _COCO_CONTACT
from htd_refine.optim.jacobian import point_jacobians, point_support

F64 = torch.float64


def _jacobians(family="smpl", T=9, seed=0):
    body = SkeletonBody(family).to(F64)
    D = 3 * (len(body.parents) - 1)
    x = 0.4 * torch.randn(T, D + 6, dtype=F64, generator=torch.Generator().manual_seed(seed))
    P, A = point_jacobians(body, x, D)
    return body, D, P, A


@pytest.mark.parametrize("family", ["smpl", "smplx"])
def test_point_support_holds_every_nonzero_of_the_analytic_jacobian_and_is_tight(family):
    body, D, _, A = _jacobians(family)
    sup = point_support(body, D)
    nz = (A != 0).any(0).any(1)  # (N, n): a column any frame's rows use
    assert sup.shape == nz.shape
    assert bool((nz <= sup).all())  # nothing nonzero outside the structure ...
    assert torch.equal(nz, sup)  # ... and at a random pose every structural column is used
    assert point_support(body, D, method="func") is None


def test_groups_partition_the_rows_and_hold_their_columns():
    body, D, _, A = _jacobians()
    n = D + 6
    J = len(body.parents)
    xi = list(range(17, 17 + J)) + list(range(17))
    sup = point_support(body, D)[xi].repeat_interleave(3, 0)
    g = row_groups(sup)
    rows = torch.cat(g.rows).sort().values
    assert torch.equal(rows, torch.arange(sup.shape[0]))  # a partition
    for r, c in zip(g.rows, g.cols):
        inside = torch.zeros(n, dtype=torch.bool)
        inside[c] = True
        assert bool((sup[r] <= inside).all())
    assert g.flop_share < 0.2  # the limbs' columns only: far fewer flops than the dense product


def _compare(dense_fn, sparse_fn, n=75):
    Hd = torch.zeros(9, 4, n, n)
    Hs = torch.zeros(9, 4, n, n)
    Hd[:] = 0.5
    Hs[:] = 0.5  # both add into what is there
    dense_fn(Hd)
    sparse_fn(Hs)
    scale = float(Hd.abs().max())
    assert float((Hd - Hs).abs().max()) <= 2e-6 * scale  # float32 rounding of another summation order
    assert float((Hd - 0.5).abs().max()) > 0.1 * scale  # something was added


def test_grouped_scalar_band_products_equal_the_dense_ones_to_rounding():
    body, D, P, A = _jacobians()
    n, J = D + 6, len(body.parents)
    xi = list(range(17, 17 + J)) + list(range(17))
    B = A[:, xi].reshape(A.shape[0], -1, n)
    M = torch.rand(A.shape[0], 4, 1, dtype=F64, generator=torch.Generator().manual_seed(1))
    g = groups_for(point_support(body, D), xi, 3, n)
    _compare(lambda H: banded.scalar_band_products(H, 0, B, M), lambda H: banded.scalar_band_products(H, 0, B, M, g))


def test_grouped_band_and_diag_products_equal_the_dense_ones_with_camera_columns():
    """Per-row weights (the camera terms: COCO-17 rotated into the camera, plus 3 camera-correction columns
    past the body's, nonzero in every row) and the contact points' per-frame products."""
    body, D, P, A = _jacobians()
    T, nb = A.shape[0], D + 6
    n = nb + 3
    gen = torch.Generator().manual_seed(2)
    R = torch.linalg.qr(torch.randn(T, 3, 3, dtype=F64, generator=gen))[0]
    C = torch.einsum("tij,tnjk->tnik", R, A[:, :17])
    C = torch.cat((C, R[:, None].expand(T, 17, 3, 3)), -1)  # ∂/∂ε
    Cf = C.reshape(T, 51, n)
    M = torch.rand(T, 4, 51, dtype=F64, generator=gen)
    sup = point_support(body, D)
    g = groups_for(sup, range(17), 3, n)
    _compare(lambda H: banded.band_products(H, 0, Cf, M, 3), lambda H: banded.band_products(H, 0, Cf, M, 3, g), n)
    ci = list(_COCO_CONTACT) + list(range(17 + len(body.parents), 21 + len(body.parents)))
    Bc = A[:, ci].reshape(T, -1, nb)
    w = torch.rand(T, Bc.shape[1], dtype=F64, generator=gen)
    gc = groups_for(sup, ci, 3, nb)
    _compare(lambda H: banded.diag_products(H, 0, Bc, w), lambda H: banded.diag_products(H, 0, Bc, w, gc))


def test_extra_columns_join_every_group_or_none():
    body, D, _, _ = _jacobians()
    sup = point_support(body, D)
    with_eps = groups_for(sup, range(17), 3, D + 9)
    without = groups_for(sup, range(17), 3, D + 9, extra=False)
    eps = torch.arange(D + 6, D + 9)
    assert all(bool(torch.isin(eps, c).all()) for c in with_eps.cols)
    assert not any(bool(torch.isin(eps, c).any()) for c in without.cols)
    assert groups_for(None, range(17), 3, D + 6) is None  # dense Jacobian: dense products
