"""PVA-Net training losses (paper Sec. 3.2):

    L_total = a_H L_H + a_V L_V + a_A L_A + a_tgm L_tgm

* L_H: heatmap MSE (image model) or keypoint MSE (regression head), weighted per
  joint by ``kp2d_weight`` (visibility / confidence).
* L_V: velocity MSE on frames t >= 1 (index ``1:``), a frame counts when it and
  its predecessor are valid.
* L_A: acceleration MSE on frames 1..L-2 (index ``1:-1``), needs t-1, t, t+1 valid.
* L_tgm: temporal gradient matching ||(H^t - H^{t-1}) - (Hgt^t - Hgt^{t-1})||^2 on
  heatmaps (or keypoints for the regression head), t >= 1, weight = the product
  of the two frames' joint weights.

Each term is a mean over its valid elements (squared error averaged over joints
and coordinates / heatmap pixels, not summed: the difference to the paper's
squared norm is a constant factor absorbed by the alphas). Non-finite targets
at masked positions are tolerated (they are zeroed before squaring).

Target dict (``targets``), all optional except where the term is enabled:
    kp2d (B, L, J, 2) box-normalized; kp2d_weight (B, L, J); heatmaps (B, L, J, h, w)
    (rendered from kp2d with ``heatmap_sigma`` when absent); vel, acc (B, L, J, 3) in
    the model's *normalized* units; vel_weight / acc_weight (B, L, J) optional;
    valid (B, L) bool.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import torch

from .heatmaps import render_gaussian_heatmaps
from .model import PVAOutput


@dataclass
class PVALossConfig:
    """Loss weights (alphas) and heatmap target width (sigma, heatmap cells)."""

    alpha_h: float = 1.0
    alpha_v: float = 1.0
    alpha_a: float = 1.0
    alpha_tgm: float = 1.0
    heatmap_sigma: float = 2.0
    # Heatmap MSE values are ~1e-3 (mostly-zero maps); this rescales L_H / L_tgm on
    # heatmaps so default alphas of 1 give comparable magnitudes (ViTPose uses 1).
    heatmap_scale: float = 1.0
    # Gaussian NLL of the uncertainty heads (model.uncertainty): the mean is detached there, so this
    # weight only sets how fast the heads learn, never what the mean learns
    alpha_unc: float = 1.0


def _gauss_nll(pred: torch.Tensor, logstd: torch.Tensor, target: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Mean Gaussian NLL (up to a constant) of the detached mean ``pred`` (..., J, 3) with one std
    ``exp(logstd)`` (..., J) per joint for the 3 axes, over entries with weight ``w`` (..., J) > 0."""
    m = w > 0
    tgt = torch.where(m[..., None], target.to(pred.dtype), pred.detach())
    sq = ((pred.detach() - tgt) ** 2).mean(-1)
    ls = logstd.float()
    nll = 0.5 * torch.nan_to_num(sq, nan=0.0, posinf=0.0) * torch.exp(-2 * ls) + ls
    wf = w.to(nll.dtype)
    return (nll * wf).sum() / wf.sum().clamp_min(1e-8)


def _weighted_mean(sq: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """sq (..., J, K) squared errors, w (..., J) weights -> scalar weighted mean over K."""
    w = w.to(sq.dtype)
    num = (torch.nan_to_num(sq, nan=0.0, posinf=0.0) * w[..., None]).sum()
    den = w.sum() * sq.shape[-1]
    return num / den.clamp_min(1e-8)


def _frame_valid(valid: torch.Tensor | None, shape: tuple[int, int], device: torch.device) -> torch.Tensor:
    if valid is None:
        return torch.ones(shape, dtype=torch.bool, device=device)
    return valid.to(device=device, dtype=torch.bool)


def _sq(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Squared error with masked (possibly NaN) targets replaced by the prediction."""
    m = mask.to(torch.bool)
    while m.dim() < pred.dim():
        m = m[..., None]
    tgt = torch.where(m, target.to(pred.dtype), pred.detach())
    return (pred - tgt) ** 2


def pva_losses(
    out: PVAOutput,
    targets: Mapping[str, torch.Tensor],
    cfg: PVALossConfig | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Compute the PVA-Net loss. Returns ``(total, {"L_H", "L_V", "L_A", "L_tgm"})``."""
    cfg = cfg or PVALossConfig()
    B, L, J = out.kp2d.shape[:3]
    dev = out.kp2d.device
    valid = _frame_valid(targets.get("valid"), (B, L), dev)
    zero = out.vel.sum() * 0.0
    terms: dict[str, torch.Tensor] = {}

    # --- keypoints: heatmaps or regression -----------------------------------------
    if "kp2d" in targets or "heatmaps" in targets:
        jw = targets.get("kp2d_weight")
        jw = torch.ones(B, L, J, device=dev) if jw is None else jw.to(dev).float()
        jw = jw * valid[..., None]
        if out.heatmaps is not None:
            hm = out.heatmaps.float()
            tgt = targets.get("heatmaps")
            if tgt is None:
                tgt = render_gaussian_heatmaps(targets["kp2d"].to(dev), hm.shape[-2], hm.shape[-1], cfg.heatmap_sigma)
            pred_f, tgt_f = hm.flatten(-2), tgt.to(dev).float().flatten(-2)  # (B, L, J, h*w)
            scale = cfg.heatmap_scale
        else:
            pred_f, tgt_f = out.kp2d.float(), targets["kp2d"].to(dev).float()
            scale = 1.0
        terms["L_H"] = scale * _weighted_mean(_sq(pred_f, tgt_f, jw > 0), jw)
        # temporal gradients of prediction vs target
        jw2 = jw[:, 1:] * jw[:, :-1]
        dp = pred_f[:, 1:] - pred_f[:, :-1]
        dt = tgt_f[:, 1:] - tgt_f[:, :-1]
        terms["L_tgm"] = scale * _weighted_mean(_sq(dp, dt, jw2 > 0), jw2)
    else:
        terms["L_H"] = zero
        terms["L_tgm"] = zero

    # --- velocity: t = 1..L-1 --------------------------------------------------------
    if "vel" in targets and L >= 2:
        fv = valid[:, 1:] & valid[:, :-1]
        w = fv[..., None].float().expand(B, L - 1, J)
        if "vel_weight" in targets:
            w = w * targets["vel_weight"].to(dev).float()[:, 1:]
        terms["L_V"] = _weighted_mean(_sq(out.vel[:, 1:].float(), targets["vel"].to(dev).float()[:, 1:], w > 0), w)
    else:
        terms["L_V"] = zero

    # --- acceleration: t = 1..L-2 ----------------------------------------------------
    if "acc" in targets and L >= 3:
        fa = valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]
        w = fa[..., None].float().expand(B, L - 2, J)
        if "acc_weight" in targets:
            w = w * targets["acc_weight"].to(dev).float()[:, 1:-1]
        terms["L_A"] = _weighted_mean(_sq(out.acc[:, 1:-1].float(), targets["acc"].to(dev).float()[:, 1:-1], w > 0), w)
    else:
        terms["L_A"] = zero

    total = (
        cfg.alpha_h * terms["L_H"]
        + cfg.alpha_v * terms["L_V"]
        + cfg.alpha_a * terms["L_A"]
        + cfg.alpha_tgm * terms["L_tgm"]
    )
    # --- uncertainty heads (optional): Gaussian NLL of the detached mean --------------------
    if out.vel_logstd is not None and "vel" in targets and L >= 2:
        fv = valid[:, 1:] & valid[:, :-1]
        w = fv[..., None].float().expand(B, L - 1, J)
        terms["L_Vu"] = _gauss_nll(
            out.vel[:, 1:].float(), out.vel_logstd[:, 1:], targets["vel"].to(dev).float()[:, 1:], w
        )
        total = total + cfg.alpha_unc * terms["L_Vu"]
    if out.acc_logstd is not None and "acc" in targets and L >= 3:
        fa = valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]
        w = fa[..., None].float().expand(B, L - 2, J)
        terms["L_Au"] = _gauss_nll(
            out.acc[:, 1:-1].float(), out.acc_logstd[:, 1:-1], targets["acc"].to(dev).float()[:, 1:-1], w
        )
        total = total + cfg.alpha_unc * terms["L_Au"]
    return total, terms
