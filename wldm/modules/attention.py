"""Transformer blocks on fused scaled-dot-product attention, with boolean masks."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head attention; ``mask`` ``[B, 1|heads, Sq, Sk]`` bool, True = may attend."""

    def __init__(self, hidden: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden {hidden} is not divisible by heads {heads}")
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(hidden, hidden)
        self.kv = nn.Linear(hidden, 2 * hidden)
        self.out = nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor, context: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        B, Sq, H = x.shape
        q = self.q(x).view(B, Sq, self.heads, -1).transpose(1, 2)  # [B, h, Sq, d]
        k, v = self.kv(context).view(B, context.shape[1], 2, self.heads, -1).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )  # [B, h, Sq, d]
        return self.out(y.transpose(1, 2).reshape(B, Sq, H))


class Block(nn.Module):
    """Pre-LayerNorm transformer block: (self- or cross-) attention then a GELU MLP."""

    def __init__(self, hidden: int, heads: int, dropout: float = 0.0, cross: bool = False) -> None:
        super().__init__()
        self.cross = cross
        self.norm1 = nn.LayerNorm(hidden)
        self.norm_ctx = nn.LayerNorm(hidden) if cross else None
        self.attn = Attention(hidden, heads, dropout)
        self.norm2 = nn.LayerNorm(hidden)
        self.mlp = nn.Sequential(nn.Linear(hidden, 4 * hidden), nn.GELU(), nn.Linear(4 * hidden, hidden))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None, context: torch.Tensor | None = None) -> torch.Tensor:
        h = self.norm1(x)
        ctx = self.norm_ctx(context) if self.cross else h
        x = x + self.drop(self.attn(h, ctx, mask))
        return x + self.drop(self.mlp(self.norm2(x)))


def causal_mask(valid: torch.Tensor) -> torch.Tensor:
    """``[B, 1, S, S]`` bool: causal attention over valid tokens (``valid`` ``[B, S]``).

    Every token may attend to itself, so no row is empty (padding tokens then carry
    junk that the caller masks out of its losses).
    """
    S = valid.shape[-1]
    tril = torch.ones(S, S, dtype=torch.bool, device=valid.device).tril()
    allowed = tril & valid[:, None, :]
    allowed = allowed | torch.eye(S, dtype=torch.bool, device=valid.device)
    return allowed[:, None]


def key_mask(valid_keys: torch.Tensor, n_queries: int) -> torch.Tensor:
    """``[B, 1, Sq, Sk]`` bool from the valid keys ``[B, Sk]``; an all-invalid row attends to key 0."""
    allowed = valid_keys.clone()
    allowed[~allowed.any(-1), 0] = True
    return allowed[:, None, None, :].expand(-1, 1, n_queries, -1)
