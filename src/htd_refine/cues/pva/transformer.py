"""Pre-norm temporal transformer with RoPE self-attention.

Masks: ``valid`` is a bool tensor (B, L), True for real frames and False for
padding. Padded frames are excluded as *keys*; their own outputs are computed
but meaningless (losses mask them out). With right-padding and default
positions, outputs at valid frames equal those of the unpadded sequence.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .rope import RotaryEmbedding


class RoPESelfAttention(nn.Module):
    """Multi-head self-attention over time with rotary q/k and SDPA.

    Args:
        dim: model width C.
        n_heads: number of heads (C % n_heads == 0, C / n_heads even).
        dropout: attention-probability dropout (training only).
        rope_base: RoPE frequency base.
    """

    def __init__(self, dim: int, n_heads: int, dropout: float = 0.0, rope_base: float = 10000.0) -> None:
        super().__init__()
        if dim % n_heads != 0:
            raise ValueError(f"dim {dim} not divisible by n_heads {n_heads}")
        self.n_heads = n_heads
        self.head_dim = dim // n_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.rope = RotaryEmbedding(self.head_dim, base=rope_base)
        self.dropout = dropout

    def forward(
        self,
        x: torch.Tensor,
        valid: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
        cos_sin: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """x: (B, L, C); valid: (B, L) bool; positions: (L,) or (B, L). Returns (B, L, C)."""
        B, L, C = x.shape
        qkv = self.qkv(x).view(B, L, 3, self.n_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # (B, H, L, D)
        q, k = self.rope(q, k, positions, cos_sin)
        attn_mask = None
        if valid is not None:
            valid = valid.to(torch.bool)
            # A sequence with no valid frame would give an all -inf softmax row (NaN);
            # let it attend everywhere instead, its outputs are masked downstream anyway.
            valid = valid | ~valid.any(dim=1, keepdim=True)
            attn_mask = valid[:, None, None, :]  # (B, 1, 1, L), True = may attend
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=attn_mask, dropout_p=self.dropout if self.training else 0.0
        )
        y = y.transpose(1, 2).reshape(B, L, C)
        return self.proj(y)


class TransformerBlock(nn.Module):
    """Pre-norm block: ``x + Attn(LN(x))`` then ``x + MLP(LN(x))``."""

    def __init__(
        self,
        dim: int,
        n_heads: int,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
        rope_base: float = 10000.0,
        attn_dropout: float = 0.0,
    ) -> None:
        super().__init__()
        hidden = int(round(dim * mlp_ratio))
        self.norm1 = nn.LayerNorm(dim)
        # Attention-probability dropout is separate (default 0): with dropout_p > 0 the
        # CPU SDPA leaves its fused kernel and training gets several times slower.
        self.attn = RoPESelfAttention(dim, n_heads, dropout=attn_dropout, rope_base=rope_base)
        self.drop1 = nn.Dropout(dropout)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(
            nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim)
        )
        self.drop2 = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        valid: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
        cos_sin: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """x: (B, L, C) -> (B, L, C)."""
        x = x + self.drop1(self.attn(self.norm1(x), valid, positions, cos_sin))
        x = x + self.drop2(self.mlp(self.norm2(x)))
        return x


class TemporalTransformer(nn.Module):
    """Stack of ``depth`` RoPE pre-norm blocks followed by a final LayerNorm.

    The final norm is needed because pre-norm residual streams are un-normalised.
    """

    def __init__(
        self,
        dim: int,
        depth: int = 8,
        n_heads: int = 4,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
        rope_base: float = 10000.0,
        attn_dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            TransformerBlock(dim, n_heads, mlp_ratio, dropout, rope_base, attn_dropout) for _ in range(depth)
        )
        self.norm = nn.LayerNorm(dim)

    def forward(
        self,
        x: torch.Tensor,
        valid: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """x: (B, L, C); valid: (B, L) bool (True = real frame). Returns (B, L, C)."""
        if len(self.blocks) == 0:
            return self.norm(x)
        if positions is None:
            positions = torch.arange(x.shape[1], device=x.device)
        cos_sin = self.blocks[0].attn.rope.cos_sin(positions)  # shared by all blocks
        for blk in self.blocks:
            x = blk(x, valid, positions, cos_sin)
        return self.norm(x)
