"""Transformer blocks (scaled-dot-product attention, boolean masks or additive biases), with a shared-prefix path."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head attention on ``F.scaled_dot_product_attention`` (fused kernels).

    ``mask`` ``[B, 1|heads, Sq, Sk]``: bool (True = may attend) or an additive bias (see
    :func:`attention_bias`; faster on SDPA's CPU kernel).
    """

    def __init__(self, hidden: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden {hidden} is not divisible by heads {heads}")
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(hidden, hidden)
        self.kv = nn.Linear(hidden, 2 * hidden)
        self.out = nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor, context: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return self.attend(x, self.kv(context), mask)

    def attend(self, x: torch.Tensor, kv: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """Attention of queries from ``x`` ``[B, Sq, H]`` over projected keys/values ``kv`` ``[B, Sk, 2H]``.

        ``kv`` is ``self.kv(context)``; computing it apart lets a shared context (the
        video tokens of several windows) be projected once.
        """
        return self.out(self.core(self.q(x), kv, mask))

    def core(self, q: torch.Tensor, kv: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """Projected queries ``[B, Sq, H]``, keys/values ``[B, Sk, 2H]`` -> heads' outputs ``[B, Sq, H]`` (before ``out``)."""
        B, Sq, H = q.shape
        q = q.view(B, Sq, self.heads, -1).transpose(1, 2)  # [B, h, Sq, d]
        k, v = kv.view(B, kv.shape[1], 2, self.heads, -1).permute(2, 0, 3, 1, 4)  # 2 x [B, h, Sk, d]
        p = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)  # [B, h, Sq, d]
        return y.transpose(1, 2).reshape(B, Sq, H)


class Packing:
    """The valid tokens of a padded ``[U, P, *]`` batch, packed as ``[N, *]`` (per-token layers skip the padding).

    ``valid`` ``[U, P]`` bool; with every token valid, packing is the identity reshape.
    Under ``torch.compile`` it is always the identity (no data-dependent shapes, no graph
    break): padding tokens are then computed, as in a plain transformer.
    """

    def __init__(self, valid: torch.Tensor) -> None:
        self.shape = valid.shape
        self.index = None
        if not torch.compiler.is_compiling() and not bool(valid.all()):
            self.index = valid.reshape(-1).nonzero().squeeze(-1)  # [N]

    def pack(self, x: torch.Tensor) -> torch.Tensor:
        """``[U, P, C]`` -> ``[N, C]``."""
        flat = x.reshape(-1, x.shape[-1])
        return flat if self.index is None else flat.index_select(0, self.index)

    def unpack(self, x: torch.Tensor) -> torch.Tensor:
        """``[N, C]`` -> ``[U, P, C]`` with zeros at the padding."""
        if self.index is not None:
            x = x.new_zeros(self.shape.numel(), x.shape[-1]).index_copy(0, self.index, x)
        return x.view(*self.shape, x.shape[-1])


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

    def forward_prefixed(
        self,
        prefix: torch.Tensor,
        packing: Packing,
        prefix_mask: torch.Tensor | None,
        x: torch.Tensor,
        mask: torch.Tensor,
        index: torch.Tensor | None,
        update_prefix: bool = True,
    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        """Causal self-attention over ``[prefix, x]`` where each prefix is shared by several rows of ``x``.

        Exactly :meth:`forward` on ``cat([prefix[index], x], 1)`` with a causal mask, but
        the prefix tokens, which attend only among themselves, are computed once per
        distinct prefix, and only the valid ones go through the per-token layers.

        Args:
            prefix: ``[N, H]`` the valid tokens of the distinct prefixes, packed by ``packing``
                (``[U, P]`` padded: e.g. the video tokens of U videos).
            prefix_mask: ``[U, 1, P, P]`` their self-attention mask.
            x: ``[B, S, H]`` the tokens after the prefix (e.g. a window of observations).
            mask: ``[B, 1, S, P + S]`` the mask of ``x``'s queries over ``[prefix[index], x]``.
            index: ``[B]`` long, the prefix of each row of ``x`` (``None``: ``U == B``, row ``b`` has prefix ``b``).
            update_prefix: ``False`` in the last block, whose prefix outputs nobody reads.

        Returns:
            ``(prefix', x')``, ``prefix'`` (packed) ``None`` when not updated.
        """
        hp, hx = self.norm1(prefix), self.norm1(x)
        kv_p = packing.unpack(self.attn.kv(hp))  # [U, P, 2H]
        kv = torch.cat([kv_p if index is None else kv_p.index_select(0, index), self.attn.kv(hx)], 1)  # [B, P+S, 2H]
        x = x + self.drop(self.attn.attend(hx, kv, mask))
        x = x + self.drop(self.mlp(self.norm2(x)))
        if not update_prefix:
            return None, x
        y = packing.pack(self.attn.core(packing.unpack(self.attn.q(hp)), kv_p, prefix_mask))  # [N, H]
        prefix = prefix + self.drop(self.attn.out(y))
        return prefix + self.drop(self.mlp(self.norm2(prefix))), x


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


def prefixed_causal_mask(prefix_valid: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``[B, 1, S, P + S]`` bool: the rows of :func:`causal_mask` over ``[prefix, x]`` that belong to ``x``.

    ``prefix_valid`` ``[B, P]``, ``valid`` ``[B, S]``; a token of ``x`` sees the valid
    prefix, the valid earlier tokens of ``x``, and itself.
    """
    S = valid.shape[-1]
    tril = torch.ones(S, S, dtype=torch.bool, device=valid.device).tril()
    own = (tril & valid[:, None, :]) | torch.eye(S, dtype=torch.bool, device=valid.device)  # [B, S, S]
    return torch.cat([prefix_valid[:, None, :].expand(-1, S, -1), own], -1)[:, None]


def attention_bias(mask: torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Boolean mask (True = may attend) -> additive bias (0 / -inf), the form SDPA's CPU kernel runs fastest.

    Built once per trunk call and shared by its blocks; every row must allow a key.
    """
    return torch.zeros(mask.shape, dtype=dtype, device=mask.device).masked_fill_(~mask, float("-inf"))
