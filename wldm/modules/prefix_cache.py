"""The video prefix of the causal trunks (``gpt``, ``dt``): its keys/values computed once per distinct video,
then the window's tokens attending to them, and the cache execution steps read from."""

from __future__ import annotations

import torch
from torch import nn

from wldm.modules.attention import Packing, attention_bias, causal_mask, pack_bucket, prefixed_causal_mask


def prefix_kv(blocks: nn.ModuleList, prefix: torch.Tensor, prefix_valid: torch.Tensor,
              bucket: int | None = None) -> list[torch.Tensor]:
    """Per block, the keys/values ``[U, P, 2H]`` that causal ``blocks`` give the tokens after ``prefix``.

    ``prefix`` ``[U, P, H]``, ``prefix_valid`` ``[U, P]``; the prefix attends causally among
    its valid tokens only, and padding tokens (a future segment past ``L``) skip the
    per-token layers. ``bucket``: of the packed tokens (:class:`Packing`; ``None``: :func:`pack_bucket`).
    """
    packing = Packing(prefix_valid, pack_bucket(prefix) if bucket is None else bucket)
    prefix_mask = attention_bias(causal_mask(prefix_valid), prefix.dtype)  # [U, 1, P, P]
    tokens = packing.pack(prefix)  # [N, H]
    last, kvs = len(blocks) - 1, []
    for i, block in enumerate(blocks):
        kv, tokens = block.prefix_step(tokens, packing, prefix_mask, update=i < last)
        kvs.append(kv)
    return kvs


def after_prefix(blocks: nn.ModuleList, kvs, prefix_valid: torch.Tensor, x: torch.Tensor,
                 valid: torch.Tensor, queries: slice | None = None) -> torch.Tensor:
    """Causal ``blocks`` over ``[prefix, x]`` given the prefix's per-block :func:`prefix_kv` ``[B, P, 2H]``.

    ``prefix_valid`` ``[B, P]``, ``x`` ``[B, S, H]``, ``valid`` ``[B, S]``; returns the ``x``
    part ``[B, S, H]``, or only the positions ``queries`` of the last block. Keys/values of
    ``P + S`` rows (a :func:`stack_kv` cache with scratch rows) take ``x``'s in their last ``S``.
    """
    mask = attention_bias(prefixed_causal_mask(prefix_valid, valid), x.dtype)  # [B, 1, S, P+S]
    scratch = kvs[0].shape[1] == prefix_valid.shape[1] + x.shape[1]
    last = len(blocks) - 1
    for i, block in enumerate(blocks):
        x = block.forward_after(x, kvs[i], mask, queries if i == last else None, scratch=scratch)
    return x


def stack_kv(kvs: list[torch.Tensor], scratch_tokens: int = 0) -> torch.Tensor:
    """Per-block ``[B, P, 2H]`` -> one cache tensor ``[B, blocks, P + scratch_tokens, 2H]``; the scratch
    rows take the keys and values of the tokens after the prefix at every :func:`after_prefix` call
    (execution only). Read back per block with ``.unbind(1)`` (views)."""
    B, P, C = kvs[0].shape
    out = kvs[0].new_zeros(B, len(kvs), P + scratch_tokens, C)
    for i, kv in enumerate(kvs):
        out[:, i, :P] = kv
    return out


def prefixed(blocks: nn.ModuleList, prefix: torch.Tensor, prefix_valid: torch.Tensor, x: torch.Tensor,
              valid: torch.Tensor, index: torch.Tensor | None, queries: slice | None = None) -> torch.Tensor:
    """Causal blocks over ``[prefix[index], x]``, each distinct prefix computed once; returns the ``x`` part.

    ``prefix`` ``[U, P, H]``, ``prefix_valid`` ``[U, P]``, ``x`` ``[B, S, H]``, ``valid``
    ``[B, S]``, ``index`` ``[B]`` (``None``: ``U == B``, row ``b`` has prefix ``b``); ``queries``:
    the positions of ``x`` the last block computes (see :func:`after_prefix`).
    """
    kvs = prefix_kv(blocks, prefix, prefix_valid)  # per block [U, P, 2H]
    if index is not None:
        kvs, prefix_valid = [kv.index_select(0, index) for kv in kvs], prefix_valid.index_select(0, index)
    return after_prefix(blocks, kvs, prefix_valid, x, valid, queries)


def video_prefix(video: torch.Tensor | None, video_mask: torch.Tensor | None, obs: torch.Tensor):
    """``(video [B, Lv, H], its mask [B, Lv])`` as a prefix: an empty one without a video, all valid without a mask."""
    B = obs.shape[0]
    if video is None:
        return obs.new_zeros(B, 0, obs.shape[-1]), torch.zeros(B, 0, dtype=torch.bool, device=obs.device)
    if video_mask is None:
        video_mask = torch.ones(video.shape[:2], dtype=torch.bool, device=video.device)
    return video, video_mask
