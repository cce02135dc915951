"""Trunks over video tokens and a window of observation (and action) tokens, registered by name.

Every trunk maps::

    video tokens [B, Lv, H] (+ mask [B, Lv], or None for no video)
    observation tokens [B, W, H] (+ mask [B, W])
    action tokens [B, W, H] (only trunks with ``uses_actions``)
    -> features at each observation position [B, W, H]

With ``video_index`` ``[B]`` (long) the video is given once per distinct video,
``[U, Lv, H]`` (+ mask ``[U, Lv]``), and row ``b`` of the window is conditioned on
video ``video_index[b]``. The video's part of every trunk does not depend on the window,
so each distinct video is encoded once: the keys/values of a causal video prefix
(``gpt``, ``dt``), of the cross-attention context (``vima``), the video embedding (``vip``).

and is causal along the window: the feature at step ``t`` sees the video and steps
``<= t`` (and, for ``dt``, actions ``< t``).
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import nn

from tensordict import TensorDict

from wldm.modules.attention import Block, attention_bias, causal_mask, key_mask
from wldm.modules.prefix_cache import after_prefix, prefix_kv, prefixed, stack_kv, video_prefix

TRUNKS: dict[str, type["Trunk"]] = {}


def register_trunk(name: str) -> Callable[[type["Trunk"]], type["Trunk"]]:
    """Class decorator: make a trunk available to configs as ``backbone=name``."""

    def deco(cls: type[Trunk]) -> type[Trunk]:
        if name in TRUNKS:
            raise ValueError(f"trunk {name!r} is already registered")
        TRUNKS[name] = cls
        cls.name = name
        return cls

    return deco


def make_trunk(name: str, **kwargs) -> "Trunk":
    """Instantiate the trunk registered as ``name``."""
    try:
        cls = TRUNKS[name]
    except KeyError:
        raise ValueError(f"unknown backbone {name!r}; registered: {sorted(TRUNKS)}") from None
    return cls(**kwargs)


class Trunk(nn.Module):
    """Base class: positional/type embeddings and the shared hyper-parameters."""

    name = "base"
    uses_actions = False

    def __init__(
        self,
        hidden: int = 120,
        layers: int = 6,
        heads: int = 6,
        max_video: int = 128,
        max_window: int = 64,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.hidden, self.layers, self.heads = hidden, layers, heads
        self.video_pos = nn.Parameter(torch.zeros(max_video, hidden))
        self.window_pos = nn.Parameter(torch.zeros(max_window, hidden))
        self.types = nn.Parameter(torch.zeros(3, hidden))  # video, observation, action
        nn.init.normal_(self.video_pos, std=0.02)
        nn.init.normal_(self.window_pos, std=0.02)
        nn.init.normal_(self.types, std=0.02)
        self.norm = nn.LayerNorm(hidden)
        self.dropout = dropout  # C-BeT's MinGPT: on the embeddings (here) and in every block (attention, residuals)
        self.drop = nn.Dropout(dropout)

    def _embed_video(self, video: torch.Tensor) -> torch.Tensor:
        if video.shape[1] > self.video_pos.shape[0]:
            raise ValueError(f"video of {video.shape[1]} frames exceeds max_video={self.video_pos.shape[0]}")
        return video + self.video_pos[: video.shape[1]] + self.types[0]

    def _embed_window(self, tokens: torch.Tensor, kind: int) -> torch.Tensor:
        if tokens.shape[1] > self.window_pos.shape[0]:
            raise ValueError(f"window of {tokens.shape[1]} steps exceeds max_window={self.window_pos.shape[0]}")
        return tokens + self.window_pos[: tokens.shape[1]] + self.types[kind]

    def forward(
        self,
        video: torch.Tensor | None,
        video_mask: torch.Tensor | None,
        obs: torch.Tensor,
        obs_mask: torch.Tensor,
        actions: torch.Tensor | None = None,
        video_index: torch.Tensor | None = None,
    ) -> torch.Tensor:
        raise NotImplementedError

    # -- execution: one new step at a time, the video encoded once per episode -----------------
    def video_cache(self, video: torch.Tensor | None, video_mask: torch.Tensor | None, batch: int,
                    window: int = 0) -> TensorDict:
        """What :meth:`step` needs of a video, computed once per episode: ``TensorDict`` of batch ``[batch]``.

        ``video`` ``[batch, Lv, H]`` tokens (``None``: no video); ``window``: the steps per
        :meth:`step` call, for trunks that reserve room for the window's keys and values
        in the cache (``0``: none; each step then concatenates). This default keeps the
        tokens and :meth:`step` runs :meth:`forward`; trunks whose video part does not
        depend on the window cache its keys/values instead.
        """
        cache = TensorDict({}, batch_size=[batch], device=None if video is None else video.device)
        if video is not None:
            cache["video"] = video
            if video_mask is not None:
                cache["valid"] = video_mask
        return cache

    def step(self, cache: TensorDict, obs: torch.Tensor, obs_mask: torch.Tensor,
             actions: torch.Tensor | None = None) -> torch.Tensor:
        """Features ``[B, H]`` at the newest window step (the last position), given :meth:`video_cache`.

        Equals ``forward(video, video_mask, obs, obs_mask, actions)[:, -1]``.
        """
        return self.forward(cache.get("video", None), cache.get("valid", None), obs, obs_mask, actions)[:, -1]


@register_trunk("gpt")
class GPTTrunk(Trunk):
    """C-BeT style: causal self-attention over ``[video tokens, observation tokens]``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.blocks = nn.ModuleList(Block(self.hidden, self.heads, self.dropout) for _ in range(self.layers))

    def forward(self, video, video_mask, obs, obs_mask, actions=None, video_index=None):
        x = self.drop(self._embed_window(obs, 1))  # [B, W, H]
        if video is None:
            mask = attention_bias(causal_mask(obs_mask), x.dtype)
            for block in self.blocks:
                x = block(x, mask)
            return self.norm(x)
        video, video_mask = video_prefix(video, video_mask, video)
        # the video tokens see only earlier video tokens: a prefix computed once per video
        x = prefixed(self.blocks, self.drop(self._embed_video(video)), video_mask, x, obs_mask, video_index)
        return self.norm(x)

    tokens_per_step = 1  # window tokens per observation

    def video_cache(self, video, video_mask, batch, window=0):
        if video is None:
            return Trunk.video_cache(self, video, video_mask, batch, window)
        video, video_mask = video_prefix(video, video_mask, video)
        kvs = prefix_kv(self.blocks, self._embed_video(video), video_mask)
        kv = stack_kv(kvs, self.tokens_per_step * window)  # [B, layers, Lv + window tokens, 2H]
        return TensorDict({"kv": kv, "valid": video_mask}, batch_size=[batch])

    def step(self, cache, obs, obs_mask, actions=None):
        if "kv" not in cache.keys():
            return Trunk.step(self, cache, obs, obs_mask, actions)
        x = after_prefix(self.blocks, cache["kv"].unbind(1), cache["valid"], self._embed_window(obs, 1), obs_mask,
                         slice(-1, None))
        return self.norm(x[:, 0])


def check_share(name: str, share: float) -> float:
    """``share`` as a float, refused unless in [0, 1] (a share of tokens or windows)."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {share}")
    return float(share)


def hide_history(actions: torch.Tensor, share: float, training: bool) -> torch.Tensor:
    """Past-motion dropout: in training, the whole action history of a ``share`` of the windows set to zero.

    ``actions``: ``[B, W, H]`` action tokens; returned as they are outside training or at share 0."""
    if not training or share <= 0:
        return actions
    keep = torch.rand(actions.shape[0], 1, 1, device=actions.device) >= share  # [B, 1, 1]: whole windows
    return actions * keep.to(actions.dtype)


@register_trunk("dt")
class DTTrunk(Trunk):
    """V-DT: causal self-attention over ``[video, o_1, a_1, o_2, a_2, ...]``; features at the ``o_t``.

    ``action_dropout``: in training, the share of action tokens replaced by zeros (each window step
    drawn apart). Behaviour cloned from a window of past actions learns to copy ``a_{t-1}``, which
    predicts ``a_t`` well in the data and nothing in a rollout (the copycat problem); hiding past
    actions at random makes the observations and the video carry the prediction.
    ``action_noise``: in training, the standard deviation of Gaussian noise added to every past action
    (in the action's units, the suites' actions lie in [-1, 1]; :class:`VideoStateEncoder` adds it before
    the action tokenizer, which would learn to outscale noise on its tokens). Unlike hiding, the tokens
    always carry the action, as in a rollout, but only to within the noise: the precision a copy would
    give has to come from the observations.
    ``history_dropout``: in training, the share of windows whose whole action history is hidden
    (past-motion dropout). Hiding tokens one by one leaves others to copy; a window without any history
    must be acted on from the observations and the video alone.
    """

    uses_actions = True

    def __init__(self, action_dropout: float = 0.0, action_noise: float = 0.0, history_dropout: float = 0.0,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        if not action_noise >= 0.0:
            raise ValueError(f"action_noise must be a standard deviation >= 0, got {action_noise}")
        self.action_dropout = check_share("action_dropout", action_dropout)
        self.action_noise = float(action_noise)
        self.history_dropout = check_share("history_dropout", history_dropout)
        self.blocks = nn.ModuleList(Block(self.hidden, self.heads, self.dropout) for _ in range(self.layers))

    def forward(self, video, video_mask, obs, obs_mask, actions=None, video_index=None):
        if actions is None:
            raise ValueError("the dt trunk needs action tokens")
        B, W, H = obs.shape
        if self.training and self.action_dropout > 0:
            keep = torch.rand(B, W, 1, device=actions.device) >= self.action_dropout  # [B, W, 1]
            actions = actions * keep.to(actions.dtype)
        actions = hide_history(actions, self.history_dropout, self.training)
        traj = torch.stack([self._embed_window(obs, 1), self._embed_window(actions, 2)], 2).reshape(B, 2 * W, H)
        traj_mask = obs_mask.repeat_interleave(2, dim=1)
        x = self.drop(traj)  # [B, 2W, H]
        observations = slice(0, None, 2)  # the features are read at the o_t: the last block computes only those
        if video is None:
            mask = attention_bias(causal_mask(traj_mask), x.dtype)
            last = len(self.blocks) - 1
            for i, block in enumerate(self.blocks):
                x = block(x, mask, queries=observations if i == last else None)
        else:
            video, video_mask = video_prefix(video, video_mask, video)
            x = prefixed(self.blocks, self.drop(self._embed_video(video)), video_mask, x, traj_mask, video_index,
                          queries=observations)
        return self.norm(x)  # [B, W, H]

    video_cache = GPTTrunk.video_cache
    tokens_per_step = 2  # o_t, a_t

    def step(self, cache, obs, obs_mask, actions=None):
        if "kv" not in cache.keys():
            return Trunk.step(self, cache, obs, obs_mask, actions)
        if actions is None:
            raise ValueError("the dt trunk needs action tokens")
        B, W, H = obs.shape
        traj = torch.stack([self._embed_window(obs, 1), self._embed_window(actions, 2)], 2).reshape(B, 2 * W, H)
        x = after_prefix(self.blocks, cache["kv"].unbind(1), cache["valid"], traj,
                         obs_mask.repeat_interleave(2, dim=1), slice(-2, -1))  # o_t: the last action token is not seen by it
        return self.norm(x[:, 0])


@register_trunk("vima")
class VIMATrunk(Trunk):
    """VIMA: alternating cross-attention (queries: trajectory; keys/values: video) and causal self-attention.

    ``actions``: the trajectory is ``[o_1, a_1, o_2, a_2, ...]``, as the paper's Appendix A has it
    ("both observations and actions in the trajectory"), with the features read at the ``o_t``;
    ``False`` (the default): observations only.
    ``history_dropout``: with ``actions``, past-motion dropout as :class:`DTTrunk` has it (in training, the
    share of windows whose whole action history is hidden).
    """

    def __init__(self, actions: bool = False, history_dropout: float = 0.0, **kwargs) -> None:
        super().__init__(**kwargs)
        if not isinstance(actions, bool):
            raise ValueError(f"actions must be true or false, got {actions!r}")
        if history_dropout and not actions:
            raise ValueError(f"history_dropout={history_dropout} hides action tokens: it needs actions=true")
        self.uses_actions = actions
        self.history_dropout = check_share("history_dropout", history_dropout)
        self.cross = nn.ModuleList(Block(self.hidden, self.heads, self.dropout, cross=True) for _ in range(self.layers))
        self.selfs = nn.ModuleList(Block(self.hidden, self.heads, self.dropout) for _ in range(self.layers))

    def _trajectory(self, obs: torch.Tensor, obs_mask: torch.Tensor,
                    actions: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Window tokens ``[B, W or 2W, H]`` and their mask: the observations, or them interleaved with the actions."""
        if not self.uses_actions:
            return self._embed_window(obs, 1), obs_mask
        if actions is None:
            raise ValueError("this vima trunk reads actions (actions=true) and got no action tokens")
        B, W, H = obs.shape
        traj = torch.stack([self._embed_window(obs, 1), self._embed_window(actions, 2)], 2).reshape(B, 2 * W, H)
        return traj, obs_mask.repeat_interleave(2, dim=1)

    def forward(self, video, video_mask, obs, obs_mask, actions=None, video_index=None):
        if self.uses_actions and actions is not None:
            actions = hide_history(actions, self.history_dropout, self.training)
        x, traj_mask = self._trajectory(obs, obs_mask, actions)
        x = self.drop(x)
        self_mask = attention_bias(causal_mask(traj_mask), x.dtype)
        if video is not None:
            video, video_mask = video_prefix(video, video_mask, obs)
            ctx = self._embed_video(video)  # [U, Lv, H]: each distinct video once
            if video_index is not None:
                video_mask = video_mask.index_select(0, video_index)  # [B, Lv]
            cross_mask = attention_bias(key_mask(video_mask, x.shape[1]), x.dtype)
        for i in range(self.layers):
            if video is not None:
                kv = self.cross[i].context_kv(ctx)  # [U, Lv, 2H]: the video's keys/values do not depend on the window
                x = self.cross[i].forward_kv(x, kv if video_index is None else kv.index_select(0, video_index), cross_mask)
            x = self.selfs[i](x, self_mask)
        x = self.norm(x)
        return x[:, 0::2] if self.uses_actions else x  # [B, W, H]: at the o_t

    def video_cache(self, video, video_mask, batch, window=0):
        if video is None:
            return Trunk.video_cache(self, video, video_mask, batch, window)
        video, video_mask = video_prefix(video, video_mask, video)
        ctx = self._embed_video(video)
        kv = stack_kv([block.context_kv(ctx) for block in self.cross])  # [B, layers, Lv, 2H]
        return TensorDict({"kv": kv, "valid": video_mask}, batch_size=[batch])

    def step(self, cache, obs, obs_mask, actions=None):
        if "kv" not in cache.keys():
            return Trunk.step(self, cache, obs, obs_mask, actions)
        x, traj_mask = self._trajectory(obs, obs_mask, actions)
        W, last = x.shape[1], self.layers - 1
        self_mask = attention_bias(causal_mask(traj_mask), x.dtype)
        cross_mask = attention_bias(key_mask(cache["valid"], W), x.dtype)
        newest = slice(-2, -1) if self.uses_actions else slice(-1, None)  # o_t (its a_t is not seen by it)
        for i, kv in enumerate(cache["kv"].unbind(1)):
            x = self.cross[i].forward_kv(x, kv, cross_mask)
            x = self.selfs[i](x, self_mask, queries=newest if i == last else None)
        return self.norm(x[:, 0])


@register_trunk("vip")
class ViPTrunk(Trunk):
    """ViP: a video embedding (bidirectional encoder, mean-pooled) conditions a causal GPT over observations.

    :meth:`embed` gives the video embedding that :class:`~wldm.objectives.ViPLoss`
    trains contrastively.
    """

    def __init__(self, embed_layers: int = 2, **kwargs) -> None:
        super().__init__(**kwargs)
        self.video_blocks = nn.ModuleList(Block(self.hidden, self.heads, self.dropout) for _ in range(embed_layers))
        self.video_norm = nn.LayerNorm(self.hidden)
        self.blocks = nn.ModuleList(Block(self.hidden, self.heads, self.dropout) for _ in range(self.layers))

    def embed(self, video: torch.Tensor, video_mask: torch.Tensor | None) -> torch.Tensor:
        """``[B, Lv, H]`` frame tokens -> ``[B, H]`` video embedding."""
        video, video_mask = video_prefix(video, video_mask, video)
        x = self._embed_video(video)
        mask = attention_bias(key_mask(video_mask, x.shape[1]), x.dtype)
        for block in self.video_blocks:
            x = block(x, mask)
        x = self.video_norm(x)
        w = video_mask.to(x.dtype)[..., None]
        return (x * w).sum(1) / w.sum(1).clamp_min(1.0)

    def forward(self, video, video_mask, obs, obs_mask, actions=None, video_index=None):
        if video is None:
            prefix = obs.new_zeros(obs.shape[0], 0, obs.shape[-1])
        else:
            embedding = self.embed(video, video_mask)  # [U, H]: each distinct video once
            if video_index is not None:
                embedding = embedding.index_select(0, video_index)  # [B, H]
            prefix = (embedding + self.types[0])[:, None]  # [B, 1, H]
        x = self.drop(torch.cat([prefix, self._embed_window(obs, 1)], 1))
        valid = torch.cat([torch.ones(prefix.shape[:2], dtype=torch.bool, device=obs.device), obs_mask], 1)
        mask = attention_bias(causal_mask(valid), x.dtype)
        for block in self.blocks:
            x = block(x, mask)
        return self.norm(x[:, prefix.shape[1] :])

    def video_cache(self, video, video_mask, batch, window=0):
        if video is None:
            return Trunk.video_cache(self, video, video_mask, batch, window)
        prefix = (self.embed(video, video_mask) + self.types[0])[:, None]  # [B, 1, H]: the embedding is a 1-token prefix
        valid = torch.ones(batch, 1, dtype=torch.bool, device=video.device)
        kv = stack_kv(prefix_kv(self.blocks, prefix, valid), window)  # [B, layers, 1 + window, 2H]
        return TensorDict({"kv": kv, "valid": valid}, batch_size=[batch])

    step = GPTTrunk.step
