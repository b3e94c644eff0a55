"""The band products of :mod:`.banded` for Jacobians that are mostly zeros, by groups of rows (issue 22: speed).

A body point's Jacobian rows are nonzero only in the columns of the joints it hangs from, Γ and τ
(:func:`~htd_refine.optim.jacobian.point_support`): a wrist in 27 of the 75 columns, a foot in 18. The
products ``B_iᵀ diag(m) B_{i+d}`` of the Gauss–Newton assembly (``R`` rows, n×n) were 80 % multiplications
by zero. Here the rows are split into a few groups (:func:`row_groups`: a limb's rows, whose nonzero
columns are within the group's columns), each group's product is taken over its own columns only, and the
entries are added into ``Hb`` by one ``index_add_``: about 10 % of the dense flops for the contact IK's 41
points, 0.55–0.6× the time here (small products run below the dense product's speed).

The result is the dense product's up to the order of the sums: an entry in columns that several groups
share (Γ, τ, the spine) is the sum of the groups' parts instead of one sum over all rows (float32
rounding, ~1e-7 relative; ``tests/optim/test_band_sparse.py`` checks both against each other).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

#: above this share of the dense flops, the dense product is used (no structure worth the scatter)
MAX_FLOP_SHARE = 0.5


@dataclass(frozen=True)
class RowGroups:
    """A partition of B's R rows; group k's rows are nonzero only within its sorted columns ``cols[k]``."""

    rows: tuple  # (LongTensor, ...) row indices into B
    cols: tuple  # (LongTensor, ...) column indices into n
    flat: torch.Tensor  # concatenated ``cols[:, None] * n + cols[None, :]`` of every group (entries of Hb[t, d])
    entries: torch.Tensor  # concatenated ``rows[:, None] * n + cols[None, :]`` of every group (entries of B[t])
    flop_share: float  # Σ rows·cols² over R·n²


_CACHE: dict = {}


def row_groups(support: torch.Tensor) -> Optional[RowGroups]:
    """Groups for rows with the (R, n) bool structure ``support``; None when the dense product is as cheap.

    Greedy: rows by decreasing count of nonzero columns, each joining the first group whose columns
    hold all of its own (a limb's joints hold the joints nearer the root), else starting one. Cached
    by the structure (it is fixed per body and term)."""
    key = (tuple(support.shape), str(support.device), support.cpu().numpy().tobytes())
    if key in _CACHE:
        return _CACHE[key]
    sup = support.cpu()
    R, n = sup.shape
    counts = sup.sum(1).tolist()
    sets: list = []
    members: list = []
    for r in sorted(range(R), key=lambda i: (-counts[i], i)):
        for k, cols in enumerate(sets):
            if bool((sup[r] <= cols).all()):
                members[k].append(r)
                break
        else:
            sets.append(sup[r].clone())
            members.append([r])
    rows = tuple(torch.tensor(sorted(m), device=support.device) for m in members)
    cols = tuple(torch.nonzero(c)[:, 0].to(support.device) for c in sets)
    share = sum(len(m) * int(c.sum()) ** 2 for m, c in zip(members, sets)) / max(1, R * n * n)
    flat = torch.cat([(c[:, None] * n + c[None, :]).reshape(-1) for c in cols])
    entries = torch.cat([(r[:, None] * n + c[None, :]).reshape(-1) for r, c in zip(rows, cols)])
    out = RowGroups(rows, cols, flat, entries, share) if share <= MAX_FLOP_SHARE else None
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = out
    return out


def _gathered(B: torch.Tensor, groups: RowGroups, dtype) -> list:
    """Each group's (F, rows, cols) block of B, in ``dtype``: one gather in B's dtype, then the conversion
    of the gathered values only (elementwise, so the same values as converting B first)."""
    F, R, n = B.shape
    G = B.reshape(F, R * n).index_select(1, groups.entries).to(dtype)
    out, o = [], 0
    for r, c in zip(groups.rows, groups.cols):
        k = len(r) * len(c)
        out.append(G[:, o:o + k].view(F, len(r), len(c)))
        o += k
    return out


def _add(Hb: torch.Tensor, s: int, d: int, F: int, parts: list, groups: RowGroups) -> None:
    n = Hb.shape[-1]
    Hb[s:s + F, d].view(F, n * n).index_add_(1, groups.flat, torch.cat(parts, 1))


def scalar_band_products(Hb: torch.Tensor, s: int, B: torch.Tensor, M: torch.Tensor, groups: RowGroups) -> None:
    """:func:`.banded.scalar_band_products` (``Hb[s+i, d] += M[i,d] · B_iᵀ B_{i+d}``, M (F,4,1)) by groups."""
    Bg = _gathered(B, groups, Hb.dtype)
    Mm = M.to(Hb.dtype)
    F = B.shape[0]
    for d in range(4):
        if F - d > 0:
            parts = [Mm[:F - d, d] * (b[:F - d].transpose(1, 2) @ b[d:]).reshape(F - d, -1) for b in Bg]
            _add(Hb, s, d, F - d, parts, groups)


def band_products(Hb: torch.Tensor, s: int, B: torch.Tensor, M: torch.Tensor, offsets: int,
                  groups: RowGroups) -> None:
    """:func:`.banded.band_products` (``Hb[s+i, d] += B_iᵀ diag(M[i,d]) B_{i+d}``, M (F,4,R)) by groups."""
    Bg = _gathered(B, groups, Hb.dtype)
    Mm = M.to(Hb.dtype)
    F = B.shape[0]
    for d in range(offsets):
        if F - d <= 0:
            break
        parts = []
        for b, r in zip(Bg, groups.rows):
            bw = b[:F - d] * Mm[:F - d, d, r, None]
            parts.append((bw.transpose(1, 2) @ b[d:]).reshape(F - d, -1))
        _add(Hb, s, d, F - d, parts, groups)


def diag_products(Hb: torch.Tensor, s: int, B: torch.Tensor, w: torch.Tensor, groups: RowGroups) -> None:
    """:func:`.banded.diag_products` (``Hb[s+i, 0] += B_iᵀ diag(w_i) B_i``, w (F,R)) by groups."""
    Bg = _gathered(B, groups, Hb.dtype)
    wm = w.to(Hb.dtype)
    F = B.shape[0]
    parts = [((b * wm[:, r, None]).transpose(1, 2) @ b).reshape(F, -1) for b, r in zip(Bg, groups.rows)]
    _add(Hb, s, 0, F, parts, groups)


def rows_support(point_support: Optional[torch.Tensor], points, per_point: int, n: int,
                 extra: bool = True) -> Optional[torch.Tensor]:
    """(len(points)·per_point, n) bool: the structure of rows ``per_point`` per point (xyz: 3; a 2D
    projection: 2) of ``points`` (indices into :func:`~htd_refine.optim.jacobian.point_jacobians`' points);
    the columns past the body's (camera corrections) are nonzero if ``extra``. None stays None (dense)."""
    if point_support is None:
        return None
    sup = point_support[torch.as_tensor(points, device=point_support.device)]
    if n > sup.shape[1]:
        pad = sup.new_full((sup.shape[0], n - sup.shape[1]), bool(extra))
        sup = torch.cat((sup, pad), 1)
    return sup.repeat_interleave(per_point, 0)


def groups_for(point_support: Optional[torch.Tensor], points, per_point: int, n: int,
               extra: bool = True) -> Optional[RowGroups]:
    """:func:`row_groups` of :func:`rows_support` (None: the dense products). CPU only: on a GPU the dense
    batched product is fast and deterministic, where ``index_add_`` adds atomically, in no fixed order."""
    if point_support is None or point_support.device.type != "cpu":
        return None
    return row_groups(rows_support(point_support, points, per_point, n, extra))
