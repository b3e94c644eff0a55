"""Heatmap <-> normalized-keypoint conversions, decoding and Gaussian targets.

Normalized keypoint coordinates (used by every PVA-Net input and output)::

    u_n = (u - c_x) / s,    v_n = (v - c_y) / s

with (u, v) pixels, (c_x, c_y) the bounding-box centre and ``s`` the bounding-box
scale in pixels, defined as the *height* of the (aspect-corrected) crop. A
256x192 crop therefore spans v_n in [-0.5, 0.5] and u_n in [-0.375, 0.375].

A heatmap of size (h, w) covers that crop; the centre of heatmap cell (row i,
col j) is at ``u_n = (j + 0.5 - w/2) / h``, ``v_n = (i + 0.5 - h/2) / h``.
Both axes are divided by ``h`` so that the mapping is isotropic.
"""

from __future__ import annotations

import torch


def heatmap_grid(
    h: int, w: int, device: torch.device | None = None, dtype: torch.dtype = torch.float32
) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalized coordinates of heatmap cell centres: u (w,), v (h,)."""
    j = torch.arange(w, device=device, dtype=dtype)
    i = torch.arange(h, device=device, dtype=dtype)
    return (j + 0.5 - w / 2) / h, (i + 0.5 - h / 2) / h


def heatmap_to_norm(ij: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Heatmap (col j, row i) float coords (..., 2) -> normalized (u_n, v_n) (..., 2)."""
    u = (ij[..., 0] + 0.5 - w / 2) / h
    v = (ij[..., 1] + 0.5 - h / 2) / h
    return torch.stack((u, v), dim=-1)


def norm_to_heatmap(kp: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Normalized (u_n, v_n) (..., 2) -> heatmap (col j, row i) float coords (..., 2)."""
    j = kp[..., 0] * h + w / 2 - 0.5
    i = kp[..., 1] * h + h / 2 - 0.5
    return torch.stack((j, i), dim=-1)


def argmax_decode(heatmaps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Hard argmax decoding (the paper's decoding; not differentiable).

    Args:
        heatmaps: (..., J, h, w).

    Returns:
        kp: (..., J, 2) normalized (u_n, v_n) of the maximum cell.
        score: (..., J) maximum heatmap value (a per-joint confidence).
    """
    h, w = heatmaps.shape[-2:]
    flat = heatmaps.flatten(-2)
    score, idx = flat.max(dim=-1)
    ij = torch.stack(((idx % w), torch.div(idx, w, rounding_mode="floor")), dim=-1).to(heatmaps.dtype)
    return heatmap_to_norm(ij, h, w), score


def soft_argmax_decode(heatmaps: torch.Tensor, beta: float = 100.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable soft-argmax: expectation of the grid under softmax(beta * H).

    ``beta`` is a temperature on heatmap values (targets peak at 1.0, so beta ~ 100
    gives a sharp but differentiable estimate). Returns kp (..., J, 2), score (..., J)
    where score is the heatmap maximum as in :func:`argmax_decode`.
    """
    h, w = heatmaps.shape[-2:]
    flat = heatmaps.flatten(-2).float()
    prob = torch.softmax(beta * flat, dim=-1).view(heatmaps.shape)
    gu, gv = heatmap_grid(h, w, heatmaps.device)
    u = (prob.sum(dim=-2) * gu).sum(dim=-1)
    v = (prob.sum(dim=-1) * gv).sum(dim=-1)
    return torch.stack((u, v), dim=-1).to(heatmaps.dtype), flat.max(dim=-1).values.to(heatmaps.dtype)


def render_gaussian_heatmaps(kp: torch.Tensor, h: int, w: int, sigma: float = 2.0) -> torch.Tensor:
    """Unnormalized Gaussian targets with peak 1 (ViTPose/MSRA style).

    Args:
        kp: (..., J, 2) normalized keypoints.
        h, w: heatmap size.
        sigma: standard deviation in heatmap cells.

    Returns:
        (..., J, h, w) float heatmaps.
    """
    ji = norm_to_heatmap(kp.float(), h, w)
    j = torch.arange(w, device=kp.device, dtype=torch.float32)
    i = torch.arange(h, device=kp.device, dtype=torch.float32)
    du = (j - ji[..., 0:1]) ** 2  # (..., J, w)
    dv = (i - ji[..., 1:2]) ** 2  # (..., J, h)
    return torch.exp(-(dv[..., :, None] + du[..., None, :]) / (2 * sigma**2))
