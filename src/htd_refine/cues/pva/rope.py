"""Rotary positional embeddings (RoPE) for temporal attention.

Positions are frame indices (float), so the same module works for any sequence
length and for non-contiguous frame sets (e.g. sub-sampled clips). Because a
rotation by angle ``w * p`` is applied to both queries and keys, the attention
logit ``<R(p_q) q, R(p_k) k>`` depends on ``p_q - p_k`` only, which is the
shift-invariance the paper relies on ("robustness to sequence length and global
phase shifts", Sec. 3.2).

Convention: "rotate-half" pairing (feature ``i`` is paired with ``i + D/2``).
"""

from __future__ import annotations

import torch
from torch import nn


def rotate_half(x: torch.Tensor) -> torch.Tensor:
    """Map ``[x1, x2] -> [-x2, x1]`` on the last dimension (split in halves)."""
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat((-x2, x1), dim=-1)


class RotaryEmbedding(nn.Module):
    """RoPE over the time axis.

    Args:
        head_dim: per-head feature size ``D`` (must be even).
        base: frequency base; frequencies are ``base^(-2i/D)``, i = 0..D/2-1.
    """

    inv_freq: torch.Tensor

    def __init__(self, head_dim: int, base: float = 10000.0) -> None:
        super().__init__()
        if head_dim % 2 != 0:
            raise ValueError(f"RoPE needs an even head_dim, got {head_dim}")
        self.head_dim = head_dim
        self.base = float(base)
        inv_freq = base ** (-torch.arange(0, head_dim, 2, dtype=torch.float32) / head_dim)
        # Not persistent: it is a pure function of (head_dim, base), both in the config,
        # so checkpoints stay independent of this implementation detail.
        self.register_buffer("inv_freq", inv_freq, persistent=False)

    def cos_sin(self, positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Angles for ``positions`` (..., L) -> cos, sin of shape (..., L, D), float32."""
        ang = positions.to(torch.float32)[..., None] * self.inv_freq.to(positions.device)
        ang = torch.cat((ang, ang), dim=-1)
        return ang.cos(), ang.sin()

    def forward(
        self,
        q: torch.Tensor,
        k: torch.Tensor,
        positions: torch.Tensor | None = None,
        cos_sin: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Rotate queries and keys.

        Args:
            q, k: (B, H, L, D).
            positions: (L,) or (B, L) frame indices; default ``arange(L)``.
            cos_sin: precomputed :meth:`cos_sin` of the positions (lets a stack of
                blocks share one table instead of recomputing it per layer).

        Returns:
            rotated q, k with the input dtype and shape.
        """
        if cos_sin is None:
            if positions is None:
                positions = torch.arange(q.shape[-2], device=q.device)
            cos_sin = self.cos_sin(positions)
        cos, sin = cos_sin
        if cos.dim() == 3:  # (B, L, D) -> broadcast over heads
            cos, sin = cos[:, None], sin[:, None]
        # Rotation done in float32: under fp16 autocast, large position*frequency
        # angles lose precision otherwise.
        qf, kf = q.float(), k.float()
        q_rot = qf * cos + rotate_half(qf) * sin
        k_rot = kf * cos + rotate_half(kf) * sin
        return q_rot.to(q.dtype), k_rot.to(k.dtype)
