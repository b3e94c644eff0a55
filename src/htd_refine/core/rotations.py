"""Axis-angle ↔ rotation-matrix conversions in plain torch (no ``roma`` import on the refine path).

``import roma`` (1.8) imports ``torch._dynamo`` (about 1.4 s of start-up on the project's 2-core
CPU) for functions the refine path never calls. These two functions are the only ones the
library uses; they are written here with the same formulas as roma 1.8.0's ``rotvec_to_rotmat``
(Rodrigues, first order below 1e-6 rad) and ``rotmat_to_rotvec`` (Markley's unit quaternion,
shortest arc, ``x / sin x`` with its Taylor branch), so results are the same to the last bit
(``tests/test_rotations.py`` compares them with roma when it is installed). roma is
BSD-3-Clause, © NAVER Corp.; the formulas are published (Markley 2008, J. Guid. Control Dyn. 31(2)).
"""
from __future__ import annotations

import torch

__all__ = ["rotvec_to_rotmat", "rotmat_to_rotvec"]


def rotvec_to_rotmat(rotvec: torch.Tensor, epsilon: float = 1e-6) -> torch.Tensor:
    """(...,3) axis-angle (rad) → (...,3,3) rotation matrices."""
    batch_shape = rotvec.shape[:-1]
    v = rotvec.reshape(-1, 3)
    theta = torch.norm(v, dim=-1)
    small = theta < epsilon
    axis = v / torch.clamp_min(theta[..., None], epsilon)  # clamped: no NaN gradients on the unused branch
    kx, ky, kz = axis[:, 0], axis[:, 1], axis[:, 2]
    s, c = torch.sin(theta), torch.cos(theta)
    omc = 1 - c
    xs, ys, zs = kx * s, ky * s, kz * s
    xyc, xzc, yzc = kx * ky * omc, kx * kz * omc, ky * kz * omc
    xxc, yyc, zzc = kx ** 2 * omc, ky ** 2 * omc, kz ** 2 * omc
    R = torch.stack([1 - yyc - zzc, xyc - zs, xzc + ys,
                     xyc + zs, 1 - xxc - zzc, -xs + yzc,
                     xzc - ys, xs + yzc, 1 - xxc - yyc], dim=-1).reshape(-1, 3, 3)
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    one = torch.ones_like(x)
    R1 = torch.stack([one, -z, y, z, one, -x, -y, x, one], dim=-1).reshape(-1, 3, 3)
    return torch.where(small[:, None, None], R1, R).reshape(*batch_shape, 3, 3)


def _inv_sinc(x: torch.Tensor) -> torch.Tensor:
    """x / sin(x), with a Taylor branch below 2·eps^(1/6) (the derivative's error crossover)."""
    mask = torch.abs(x) < 2.0 * torch.finfo(x.dtype).eps ** (1 / 6)
    den = torch.where(mask, torch.ones_like(x), torch.sin(x))
    return torch.where(mask, 1 + x ** 2 / 6 + 7 * x ** 4 / 360, x / den)


def rotmat_to_rotvec(R: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation matrices → (...,3) axis-angle (rad, norm ≤ π)."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = (row.unbind(-1) for row in R.transpose(-1, -2).unbind(-2))
    x = torch.stack([1 + a11 - a22 - a33, a12 + a21, a13 + a31, a23 - a32,
                     a21 + a12, 1 + a22 - a33 - a11, a23 + a32, a31 - a13,
                     a31 + a13, a32 + a23, 1 + a33 - a11 - a22, a12 - a21,
                     a23 - a32, a31 - a13, a12 - a21, 1 + a11 + a22 + a33], dim=-1).unflatten(-1, (4, 4))
    i = x.diagonal(dim1=-2, dim2=-1).argmax(dim=-1)
    q = torch.gather(x, -2, i[..., None, None].expand(*i.shape, 1, 4))[..., 0, :]
    q = q / torch.norm(q, dim=-1, keepdim=True)  # unit quaternion, XYZW
    batch_shape = q.shape[:-1]
    q = q.reshape(-1, 4).clone()
    q = q * ((q[:, 3] > 0).to(q.dtype) * 2.0 - 1.0)[:, None]  # shortest arc: w > 0
    half = torch.atan2(torch.norm(q[:, :3], dim=1), q[:, 3])
    return (2.0 * _inv_sinc(half)[:, None] * q[:, :3]).reshape(*batch_shape, 3)
