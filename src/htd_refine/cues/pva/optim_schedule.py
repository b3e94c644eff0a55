"""Optimizer, LR schedule and one training step (supp. B).

AdamW, lr 2e-4, halved at 40 %, 60 % and 80 % of training (the paper's epochs
40/60/80 of 100), stepped once per optimizer step; or (``schedule="cosine"``) a linear
warm-up over ``warmup`` of the steps then a cosine decay to ``final`` × lr at the last step,
so the schedule reaches its end exactly when the planned steps are done. Mixed precision (fp16 autocast
+ GradScaler) is used only on CUDA; elsewhere the step runs in fp32.
"""

from __future__ import annotations

from typing import Mapping

import torch
from torch import nn

from .losses import PVALossConfig, pva_losses
from .model import PVANet

MILESTONES = (0.4, 0.6, 0.8)


def step_lr_factor(
    step: int, total_steps: int, milestones: tuple[float, ...] = MILESTONES, gamma: float = 0.5
) -> float:
    """LR multiplier at ``step``: gamma ** (number of milestones passed)."""
    passed = sum(step >= int(round(m * total_steps)) for m in milestones)
    return gamma**passed


def cosine_lr_factor(step: int, total_steps: int, warmup: float = 0.03, final: float = 0.02) -> float:
    """LR multiplier: linear warm-up over ``warmup`` × total steps, cosine to ``final`` at the end."""
    import math

    w = max(1, int(round(warmup * total_steps)))
    if step < w:
        return (step + 1) / w
    x = min(1.0, (step - w) / max(1, total_steps - w))
    return final + (1 - final) * 0.5 * (1 + math.cos(math.pi * x))


def make_optimizer(
    model: nn.Module,
    total_steps: int,
    lr: float = 2e-4,
    weight_decay: float = 0.01,
    milestones: tuple[float, ...] = MILESTONES,
    schedule: str = "step",
) -> tuple[torch.optim.AdamW, torch.optim.lr_scheduler.LambdaLR]:
    """AdamW over trainable parameters (frozen backbone excluded) + step LambdaLR.

    Norm / bias parameters get no weight decay.
    """
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        (no_decay if p.dim() <= 1 or name.endswith("mask_token") or "base_gain" in name else decay).append(p)
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=lr
    )
    if schedule == "cosine":
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: cosine_lr_factor(s, total_steps))
    elif schedule == "step":
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: step_lr_factor(s, total_steps, milestones))
    else:
        raise ValueError(f"unknown LR schedule {schedule!r} (use 'step' or 'cosine')")
    return opt, sched


def _to_device(batch: Mapping[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: (v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}


def train_step(
    model: PVANet,
    batch: Mapping[str, torch.Tensor],
    optimizer: torch.optim.Optimizer,
    scaler: "torch.amp.GradScaler | None" = None,
    loss_cfg: PVALossConfig | None = None,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
    grad_clip: float | None = 1.0,
) -> dict[str, float]:
    """One optimization step.

    ``batch`` holds the model inputs (see :mod:`.encoders`) and the targets of
    :func:`.losses.pva_losses`, except that ``vel`` / ``acc`` are *physical*
    (m/s, m/s^2); they are normalized here with the model's :class:`TargetStats`.
    On CUDA a GradScaler is created lazily if ``scaler`` is None — pass one in to
    keep its state across steps. Returns floats: ``loss`` and each term.
    """
    device = next(model.parameters()).device
    batch = _to_device(batch, device)
    targets = dict(batch)
    targets["vel"], targets["acc"] = model.normalize_targets(batch.get("vel"), batch.get("acc"))
    targets = {k: v for k, v in targets.items() if v is not None}
    use_amp = device.type == "cuda"
    if use_amp and scaler is None:
        scaler = torch.amp.GradScaler("cuda")
    model.train()
    optimizer.zero_grad(set_to_none=True)
    with torch.autocast(device_type="cuda", dtype=torch.float16, enabled=use_amp):
        out = model(batch)
    # Loss in fp32 outside autocast: squared small differences underflow in fp16.
    loss, terms = pva_losses(out, targets, loss_cfg)
    params = [p for g in optimizer.param_groups for p in g["params"]]
    if use_amp and scaler is not None:
        scaler.scale(loss).backward()
        if grad_clip is not None:
            scaler.unscale_(optimizer)
            torch.nn.utils.clip_grad_norm_(params, grad_clip)
        scaler.step(optimizer)
        scaler.update()
    else:
        loss.backward()
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(params, grad_clip)
        optimizer.step()
    if scheduler is not None:
        scheduler.step()
    return {"loss": float(loss.detach()), **{k: float(v.detach()) for k, v in terms.items()}}
