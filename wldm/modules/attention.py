"""Transformer blocks (scaled-dot-product attention, boolean masks or additive biases), with a shared-prefix path.

A causal prefix (the video tokens of ``gpt``/``dt``) attends only among itself, so its
per-block keys and values (:meth:`Block.prefix_step`) can be computed once per distinct
prefix and reused by every row that follows it (:meth:`Block.forward_after`): once per
video in a training batch, once per episode at execution.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

LOW_PRECISION = (torch.bfloat16, torch.float16)  # dtypes that Attention runs as matmul_attention on CPU
PACK_BUCKET = 64  # packed token rows are a multiple of this in low precision on CPU (see Packing)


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
        if q.device.type == "cpu" and q.dtype in LOW_PRECISION:
            y = matmul_attention(q, k, v, mask, p)  # [B, h, Sq, d]
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)  # [B, h, Sq, d]
        return y.transpose(1, 2).reshape(B, Sq, H)


def matmul_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None,
                     dropout_p: float = 0.0) -> torch.Tensor:
    """Attention as two matmuls and a float32 softmax: ``q`` ``[B, h, Sq, d]``, ``k``/``v`` ``[B, h, Sk, d]``.

    What :class:`Attention` runs for bfloat16/float16 on CPU (e.g. under ``torch.autocast``):
    there SDPA's fused CPU kernel is several times slower than its float32 path at these
    sizes (head size 10-20, under 100 keys), while the two matmuls run on the CPU's
    low-precision units. ``mask``: bool (True = may attend) or an additive bias.
    """
    scores = torch.matmul(q, k.transpose(-1, -2)) * q.shape[-1] ** -0.5  # [B, h, Sq, Sk]
    if mask is not None:
        scores = scores.masked_fill(~mask, float("-inf")) if mask.dtype == torch.bool else scores + mask
    weights = F.dropout(scores.float().softmax(-1), dropout_p, training=dropout_p > 0).to(v.dtype)
    return torch.matmul(weights, v)


class Packing:
    """The valid tokens of a padded ``[U, P, *]`` batch, packed as ``[N, *]`` (per-token layers skip the padding).

    ``valid`` ``[U, P]`` bool; with every token valid, packing is the identity reshape.
    Under ``torch.compile`` it is always the identity (no data-dependent shapes, no graph
    break): padding tokens are then computed, as in a plain transformer.

    ``bucket > 1`` rounds the packed rows up to a multiple of ``bucket`` (repeats of a valid
    token, dropped again by :meth:`unpack`, so results are unchanged): a batch of another
    size then mostly reuses the matmul kernels of earlier batches. oneDNN builds a kernel
    per matrix shape for bfloat16 on CPU, and the valid token count changes every batch.
    """

    def __init__(self, valid: torch.Tensor, bucket: int = 1) -> None:
        if bucket < 1:
            raise ValueError(f"bucket must be a positive number of rows, got {bucket}")
        self.shape = valid.shape
        self.index = None
        self.n = valid.numel()
        if not torch.compiler.is_compiling() and not bool(valid.all()):
            index = valid.reshape(-1).nonzero().squeeze(-1)  # [N]
            self.n = index.numel()
            pad = -self.n % bucket if self.n else 0
            self.index = torch.cat([index, index[:1].expand(pad)]) if pad else index  # [N + pad]

    def pack(self, x: torch.Tensor) -> torch.Tensor:
        """``[U, P, C]`` -> ``[N, C]``."""
        flat = x.reshape(-1, x.shape[-1])
        return flat if self.index is None else flat.index_select(0, self.index)

    def unpack(self, x: torch.Tensor) -> torch.Tensor:
        """``[N, C]`` -> ``[U, P, C]`` with zeros at the padding."""
        if self.index is not None:
            n = self.n
            x = x.new_zeros(self.shape.numel(), x.shape[-1]).index_copy(0, self.index[:n], x[:n])
        return x.view(*self.shape, x.shape[-1])


def pack_bucket(x: torch.Tensor) -> int:
    """The :class:`Packing` bucket for tokens ``x``: :data:`PACK_BUCKET` rows where matmuls run in bfloat16/float16
    on CPU (``x``'s dtype or autocast), else 1 (other kernels do not depend on the exact shape)."""
    if x.device.type != "cpu":
        return 1
    autocast_low = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") in LOW_PRECISION
    low = x.dtype in LOW_PRECISION or autocast_low
    return PACK_BUCKET if low else 1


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

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None, context: torch.Tensor | None = None,
                queries: slice | None = None) -> torch.Tensor:
        """``x`` ``[B, S, H]`` -> ``[B, S, H]``; ``queries`` (self-attention, e.g. ``slice(-1, None)``)
        computes only those positions' outputs, all of ``x`` still giving keys and values."""
        if self.cross:
            return self.forward_kv(x, self.context_kv(context), mask)
        h = self.norm1(x)
        return self._attend_mlp(x, h, self.attn.kv(h), mask, queries)

    def _attend_mlp(self, x: torch.Tensor, h: torch.Tensor, kv: torch.Tensor, mask: torch.Tensor | None,
                    queries: slice | None = None) -> torch.Tensor:
        """The residual attention over ``kv`` and the MLP, for the positions ``queries`` of ``x`` (all if ``None``)."""
        if queries is not None:
            x, h, mask = x[:, queries], h[:, queries], None if mask is None else mask[:, :, queries]
        x = x + self.drop(self.attn.attend(h, kv, mask))
        return x + self.drop(self.mlp(self.norm2(x)))

    def context_kv(self, context: torch.Tensor) -> torch.Tensor:
        """A cross block's keys/values ``[B, Sk, 2H]`` of ``context`` ``[B, Sk, H]`` (cacheable per context)."""
        return self.attn.kv(self.norm_ctx(context))

    def forward_kv(self, x: torch.Tensor, kv: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """:meth:`forward` of a cross block given its context's :meth:`context_kv`."""
        return self._attend_mlp(x, self.norm1(x), kv, mask)

    def prefix_step(
        self, prefix: torch.Tensor, packing: Packing, prefix_mask: torch.Tensor | None, update: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The prefix's own pass: its keys/values ``[U, P, 2H]`` for the tokens after it, and
        its packed output ``[N, H]`` (``None`` without ``update``)."""
        hp = self.norm1(prefix)
        kv_p = packing.unpack(self.attn.kv(hp))  # [U, P, 2H]
        if not update:
            return kv_p, None
        y = packing.pack(self.attn.core(packing.unpack(self.attn.q(hp)), kv_p, prefix_mask))  # [N, H]
        prefix = prefix + self.drop(self.attn.out(y))
        return kv_p, prefix + self.drop(self.mlp(self.norm2(prefix)))

    def forward_after(
        self, x: torch.Tensor, kv_prefix: torch.Tensor, mask: torch.Tensor, queries: slice | None = None,
        scratch: bool = False,
    ) -> torch.Tensor:
        """The tokens ``x`` ``[B, S, H]`` after a prefix whose keys/values are ``kv_prefix`` ``[B, P, 2H]``.

        ``mask`` ``[B, 1, S, P + S]``; ``queries`` (e.g. ``slice(-1, None)``) computes only
        those positions' outputs (all of ``x`` still gives keys and values): ``[B, S', H]``.
        With ``scratch`` (inference only), ``kv_prefix`` is ``[B, P + S, 2H]`` and ``x``'s keys
        and values are written into its last ``S`` rows instead of a fresh concatenation.
        """
        hx = self.norm1(x)
        if scratch:
            kv = kv_prefix  # [B, P+S, 2H]
            kv[:, kv.shape[1] - x.shape[1] :] = self.attn.kv(hx)
        else:
            kv = torch.cat([kv_prefix, self.attn.kv(hx)], 1)  # [B, P+S, 2H]
        return self._attend_mlp(x, hx, kv, mask, queries)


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
    bias = torch.where(mask, 0.0, float("-inf"))  # float32
    return bias if dtype == bias.dtype else bias.to(dtype)
