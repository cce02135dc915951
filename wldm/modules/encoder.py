"""The video-state encoder ``g(h_v | s, v)``: tokenizers, a registered trunk, a Gaussian head."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import nn

from wldm.modules.heads import GaussianHead
from wldm.modules.tokenizers import StateTokenizer, make_frame_tokenizer
from wldm.modules.trunks import make_trunk


class VideoStateEncoder(nn.Module):
    """Encode a window of observations conditioned on a video into ``h_v`` per step.

    Args:
        backbone: a registered trunk (``"gpt"``, ``"dt"``, ``"vima"``, ``"vip"``).
        obs_dim, act_dim: observation and action sizes.
        frames: video frames are ``"state"`` vectors (``frame_dim``), ``"task"`` one-hots (``frame_dim``
            tasks) or ``"pixels"``.
        sees_video: ``False`` for the ``state_only`` prior (no video tokens at all).
        hidden, layers, heads: trunk size; ``repr_dim`` the size of ``h_v``.
        deterministic: zero-scale representation (baselines).
        trunk_kwargs: the trunk's own keyword arguments (beyond the shared sizes and dropout).
        standardise_obs: standardise observations and state video frames by statistics set with
            :meth:`set_observation_statistics` (video frames are observations of the demonstration).
    """

    def __init__(
        self,
        backbone: str,
        obs_dim: int,
        act_dim: int,
        frames: str = "state",
        frame_dim: int | None = None,
        image_size: int = 64,
        sees_video: bool = True,
        hidden: int = 120,
        layers: int = 6,
        heads: int = 6,
        repr_dim: int | None = None,
        deterministic: bool = False,
        max_video: int = 128,
        max_window: int = 64,
        dropout: float = 0.0,
        trunk_kwargs: dict | None = None,
        standardise_obs: bool = False,
    ) -> None:
        super().__init__()
        self.backbone, self.sees_video = backbone, sees_video
        self.trunk = make_trunk(
            backbone, hidden=hidden, layers=layers, heads=heads, max_video=max_video, max_window=max_window,
            dropout=dropout, **(trunk_kwargs or {}),
        )
        self.obs_tokenizer = StateTokenizer(obs_dim, hidden, standardise_obs)
        self.frame_tokenizer = (make_frame_tokenizer(frames, frame_dim or obs_dim, hidden, image_size, standardise_obs)
                                if sees_video else None)
        self.action_tokenizer = StateTokenizer(act_dim, hidden) if self.trunk.uses_actions else None
        self.head = GaussianHead(hidden, repr_dim or hidden, deterministic=deterministic)

    def set_observation_statistics(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Standardise observations (and state video frames) by ``mean``, ``std`` ``[obs_dim]``; needs
        ``standardise_obs=True``."""
        self.obs_tokenizer.set_statistics(mean, std)
        if isinstance(self.frame_tokenizer, StateTokenizer) and self.frame_tokenizer.standardise:
            self.frame_tokenizer.set_statistics(mean, std)

    @property
    def uses_actions(self) -> bool:
        return self.trunk.uses_actions

    def state_tokens(self, observation: torch.Tensor) -> torch.Tensor:
        """``[*B, obs_dim]`` -> ``[*B, hidden]``: the token of each state, as the trunk reads it (what a
        decoder that reads the state, ``f_theta(a | s_t, h_v)``, gets beside ``h_v``)."""
        return self.obs_tokenizer(observation)

    def features(
        self,
        observation: torch.Tensor,
        mask: torch.Tensor,
        video: torch.Tensor | None = None,
        video_mask: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
        video_index: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Trunk features ``[B, W, hidden]``.

        With ``video_index`` ``[B]`` the ``video`` holds the distinct videos ``[U, L, *frame]``
        and row ``b`` is conditioned on ``video[video_index[b]]`` (each video tokenized once).
        """
        obs_tokens = self.obs_tokenizer(observation)  # [B, W, H]
        video_tokens = None
        if self.sees_video:
            if video is None:
                raise ValueError("this encoder conditions on a video but got none")
            video_tokens = self.frame_tokenizer(video)  # [B, L, H]
        act_tokens = None
        if self.action_tokenizer is not None:
            if action is None:
                raise ValueError(f"the {self.backbone} trunk needs the window's actions")
            noise = getattr(self.trunk, "action_noise", 0.0)
            if self.training and noise > 0:
                # in the actions' units, before the tokenizer: noise on its tokens it would learn to outscale
                action = action + noise * torch.randn_like(action)  # [B, W, A]
            act_tokens = self.action_tokenizer(action)
        return self.trunk(video_tokens, video_mask, obs_tokens, mask, act_tokens, video_index)

    def forward(
        self,
        observation: torch.Tensor,
        mask: torch.Tensor,
        video: torch.Tensor | None = None,
        video_mask: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
        video_index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loc, scale)`` ``[B, W, repr_dim]`` of ``h_v`` at each window step (``video_index``: see :meth:`features`)."""
        return self.head(self.features(observation, mask, video, video_mask, action, video_index))

    def encode_video(self, video: torch.Tensor | None, video_mask: torch.Tensor | None, batch: int,
                     window: int = 0) -> TensorDict:
        """The per-episode part of execution: the trunk's cache of ``video`` ``[batch, L, *frame]``.

        For ``gpt``/``dt`` (causal video prefix) and ``vip`` the keys/values every block
        gives the window, for ``vima`` those of its cross-attention context; see :meth:`step`.
        ``window`` (the steps of each :meth:`step` call) reserves room in the cache for the
        window's own keys and values, which each step then overwrites: the cache is the
        executing policy's scratch space, not to be shared by two windows.
        """
        tokens = None
        if self.sees_video:
            if video is None:
                raise ValueError("this encoder conditions on a video but got none")
            tokens = self.frame_tokenizer(video)  # [B, L, H]
        return self.trunk.video_cache(tokens, video_mask, batch, window)

    def tokenize(self, observation: torch.Tensor, action: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Observation tokens ``[*B, hidden]``, and action tokens where the trunk uses actions and
        ``action`` is given (else ``None``).

        Tokens do not depend on their position, so an executing policy tokenizes each
        step once and keeps a window of tokens for :meth:`step`.
        """
        act_tokens = None
        if self.action_tokenizer is not None and action is not None:
            act_tokens = self.action_tokenizer(action)
        return self.obs_tokenizer(observation), act_tokens

    def step(
        self, cache: TensorDict, obs_tokens: torch.Tensor, mask: torch.Tensor, action_tokens: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loc, scale)`` ``[B, repr_dim]`` of ``h_v`` at the newest step of the window only.

        With ``cache = encode_video(video, video_mask, B)`` and ``obs_tokens, action_tokens =
        tokenize(observation, action)`` (``[B, W, hidden]``) this equals
        ``forward(observation, mask, video, video_mask, action)`` at position ``-1``, at a
        fraction of the cost: the video is not recomputed and the last block computes one query.
        """
        return self.head(self.step_features(cache, obs_tokens, mask, action_tokens))

    def step_features(
        self, cache: TensorDict, obs_tokens: torch.Tensor, mask: torch.Tensor, action_tokens: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Trunk features ``[B, hidden]`` at the newest step (:meth:`step` before the Gaussian head)."""
        if self.action_tokenizer is not None and action_tokens is None:
            raise ValueError(f"the {self.backbone} trunk needs the window's action tokens")
        return self.trunk.step(cache, obs_tokens, mask, action_tokens)

    def video_embedding(self, video: torch.Tensor, video_mask: torch.Tensor | None) -> torch.Tensor:
        """``[B, hidden]`` embedding of a whole video (the ``vip`` trunk only)."""
        if not hasattr(self.trunk, "embed"):
            raise TypeError(f"the {self.backbone} trunk has no video embedding")
        return self.trunk.embed(self.frame_tokenizer(video), video_mask)
