"""The contact IK of :mod:`htd_refine.optim.postproc` as a banded least-squares problem for :func:`lm_solve`.

The IK objective ``w_c E_contact + w_keep E_keep + w_smooth E_smooth + w_param E_param`` is a
sum of squares with the same structure as the refinement energy: E_contact (8 contact points)
and E_keep (skeleton joints + COCO-17) per frame, E_smooth a third difference over 4 frames of
the correction on the same points, E_param the identity. So the Gauss–Newton matrix is
block-banded (half-bandwidth 3; assembled with :mod:`.banded`) and
:func:`~htd_refine.optim.solver_lm.lm_solve` solves it in
a few iterations; the problem is nearly quadratic (small corrections), so one full iteration
and a chord step or two usually reach the optimum.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from .band_sparse import groups_for
from .banded import add_jt, diag_products, scalar_band_products, stencil, zeros_buffer
from .body_halves import body_forward
from .gn_halves import assemble
from .gn_terms import CHUNK_FRAMES
from .jacobian import point_jacobians, point_support

#: COCO-17 indices of the contact joints among the points of point_jacobians (COCO first)
_COCO_CONTACT = (15, 16, 9, 10)


@dataclass
class IKProblem:
    """x (T,n) = ``[body_pose, global_orient, transl]``; ``x_init`` = the refined parameters."""

    body: object
    D: int
    betas: Optional[torch.Tensor]
    x_init: torch.Tensor
    X_ref: torch.Tensor  # (T, J+17, 3) joints then COCO-17 of the refined motion
    targets: torch.Tensor  # (T, 8, 3) contact targets
    w_c: torch.Tensor  # (8,) 1 for points that are ever stationary
    w_contact: float
    w_keep: float
    w_smooth: float
    w_param: float
    fixed_frames: int = 0
    x_start: Optional[torch.Tensor] = None

    @property
    def T(self) -> int:
        return self.x_init.shape[0]

    def _parts(self, o):
        X = torch.cat((o.joints, o.coco17), dim=1)
        C = torch.cat((o.coco17[:, list(_COCO_CONTACT)], o.feet), dim=1)
        return X, C

    def energy(self, x: torch.Tensor):
        D, T = self.D, self.T
        o = body_forward(self.body, x[:, D:D + 3], x[:, :D], x[:, D + 3:D + 6], self.betas)  # two halves
        X, C = self._parts(o)
        e_contact = ((C - self.targets).square().sum(-1) * self.w_c).sum(-1).mean()
        dX = X - self.X_ref
        e_keep = dX.square().sum((-1, -2)).mean()
        e_smooth = x.new_zeros(())
        if T > 3:
            d3 = dX[3:] - 3 * dX[2:-1] + 3 * dX[1:-2] - dX[:-3]
            e_smooth = d3.square().sum((-1, -2)).mean()
        e_param = (x - self.x_init).square().sum(-1).mean()
        total = self.w_contact * e_contact + self.w_keep * e_keep + self.w_smooth * e_smooth + self.w_param * e_param
        return total, {"contact": e_contact, "keep": e_keep, "smooth": e_smooth, "param": e_param}

    def system(self, x: torch.Tensor, jacobian: str = "auto", matrix_dtype=None, chunk: int = CHUNK_FRAMES):
        """(E, g, Hb) as :func:`~htd_refine.optim.solver_lm.gn_system` (g = half the gradient)."""
        T, n = x.shape
        D = self.D
        mdt = matrix_dtype or x.dtype
        g = x.new_zeros(T, n)
        Hb = zeros_buffer(self, "_Hb", (T, 4, n, n), mdt, x.device)
        E = x.new_zeros(())
        sup = point_support(self.body, D, jacobian, x.device)  # A's zero structure (None: dense products)

        def add(s, e, E, g, Hb):
            f = min(T, e + 3)
            F = f - s
            P, A = point_jacobians(self.body, x[s:f], D, self.betas, jacobian)
            J = P.shape[1] - 21
            xi = list(range(17, 17 + J)) + list(range(17))
            ci = list(_COCO_CONTACT) + list(range(17 + J, 21 + J))
            # keep + smooth on X (world), scalar weights: M (F,4,1)
            B = A[:, xi].reshape(F, -1, n)
            dX = (P[:, xi] - self.X_ref[s:f]).reshape(F, -1)
            M = x.new_zeros(F, 4, 1)
            adj = x.new_zeros(F, dX.shape[1])
            Fk = e - s
            wk = self.w_keep / T
            M[:Fk, 0] += wk
            adj[:Fk] += wk * dX[:Fk]
            E = E + wk * (dX[:Fk] ** 2).sum()
            u_hi = min(e, T - 3)
            if self.w_smooth and u_hi > s:
                U = u_hi - s
                res = dX[3:U + 3] - 3 * dX[2:U + 2] + 3 * dX[1:U + 1] - dX[:U]
                E = E + stencil(M, adj, 0, (-1.0, 3.0, -3.0, 1.0), x.new_full((U, 1), self.w_smooth / (T - 3)), res)
            scalar_band_products(Hb, s, B, M, groups=groups_for(sup, xi, 3, n))
            add_jt(g, s, B, adj)
            # contact, per frame
            Bc = A[:Fk, ci].reshape(Fk, -1, n)
            rc = (P[:Fk, ci] - self.targets[s:e]).reshape(Fk, -1)
            wc = (self.w_contact / T) * self.w_c.repeat_interleave(3).to(x)[None].expand(Fk, -1)
            E = E + (wc * rc * rc).sum()
            add_jt(g, s, Bc, wc * rc)
            diag_products(Hb, s, Bc, wc, groups=groups_for(sup, ci, 3, n))
            return E

        E = assemble(T, chunk, add, E, g, Hb)  # in turn, or two halves in two threads (gn_halves)
        wp = self.w_param / T
        dx = x - self.x_init
        E = E + wp * (dx * dx).sum()
        g += wp * dx
        Hb[:, 0] += wp * torch.eye(n, dtype=mdt, device=x.device)
        return E, g, Hb
