"""Policy assembly: ``make_policy`` builds the parts, :class:`VideoConditionedPolicy` executes.

At execution only the encoder ``g_phi`` (with its representation head) and the
action decoder ``f_theta`` run; the prior, its action decoder and the skill decoder
exist for training only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from wldm.data.kmeans import ActionKMeans
from wldm.modules.encoder import VideoStateEncoder
from wldm.modules.heads import BeTHead, SkillHead, decoder_state
from wldm.modules.trunks import TRUNKS

PRIORS = ("video", "state_only")


@dataclass
class PolicyConfig:
    """Everything that shapes the networks (saved with checkpoints).

    Defaults are the paper's Meta-World sizes (6 layers, 6 heads, hidden 120, window 20).
    """

    backbone: str = "gpt"
    obs_dim: int = 20
    act_dim: int = 4
    frames: str = "state"
    frame_dim: int | None = None
    image_size: int = 64
    hidden: int = 120
    layers: int = 6
    heads: int = 6
    repr_dim: int | None = None
    window: int = 20
    video_frames: int = 64
    future_max: int = 40
    skill_horizon: int = 10
    prior: str | None = "video"  # "video", "state_only", or None (no prior: V-BET and friends)
    skill_head: bool = True
    deterministic: bool = False
    dropout: float = 0.0
    trunk_kwargs: dict = field(default_factory=dict)  # the trunk's own keyword arguments (e.g. dt's action_dropout)
    standardise_obs: bool = False  # observations and state frames standardised by the training split's statistics
    decoder_state: bool = False  # the action, prior and skill decoders read s_t beside h_v (the paper's Eq. 1 and 6)

    def __post_init__(self) -> None:
        if self.backbone not in TRUNKS:
            raise ValueError(f"unknown backbone {self.backbone!r}; registered: {sorted(TRUNKS)}")
        if self.prior is not None and self.prior not in PRIORS:
            raise ValueError(f"prior must be one of {PRIORS} or None, got {self.prior!r}")


class EncoderModule(TensorDictModule):
    """A :class:`~wldm.modules.VideoStateEncoder` on TensorDicts: reads ``"observation"`` ``[B, W, obs_dim]``,
    ``"mask"`` ``[B, W]``, the video and its mask (``(group, "video")``, ``(group, "mask")``; with
    ``(group, "index")`` ``[B]`` when ``B`` windows share fewer videos) and, for trunks that use them,
    ``"action"``; writes ``(out_prefix, "loc")`` and ``(out_prefix, "scale")`` ``[B, W, repr_dim]``.

    ``input_keys`` maps each of the encoder's arguments to the key it is read from.
    """

    def __init__(self, encoder: VideoStateEncoder, group: str, out_prefix: str) -> None:
        keys = {"observation": "observation", "mask": "mask"}  # encoder argument -> tensordict key
        if encoder.sees_video:
            keys |= {"video": (group, "video"), "video_mask": (group, "mask"), "video_index": (group, "index")}
        if encoder.uses_actions:
            keys["action"] = "action"
        super().__init__(encoder, in_keys=keys, out_to_in_map=True,  # {argument: key}
                         out_keys=[(out_prefix, "loc"), (out_prefix, "scale")])
        self.input_keys = keys


@dataclass
class PolicyParts:
    """The networks of a video-conditioned policy and its training-only companions.

    ``encoder`` and ``prior`` are ``TensorDictModule``s writing ``("repr", "loc"|"scale")``
    and ``("prior", "loc"|"scale")``; the heads are plain modules applied to ``h_v``.
    """

    config: PolicyConfig
    kmeans: ActionKMeans
    encoder: TensorDictModule
    action_head: BeTHead
    prior: TensorDictModule | None = None
    prior_action_head: BeTHead | None = None
    skill_head: SkillHead | None = None

    def modules(self) -> nn.ModuleDict:
        """All trainable parts in one ``ModuleDict`` (for optimizers and state dicts)."""
        parts = {"encoder": self.encoder, "action_head": self.action_head}
        for name in ("prior", "prior_action_head", "skill_head"):
            if getattr(self, name) is not None:
                parts[name] = getattr(self, name)
        return nn.ModuleDict(parts)

    def policy(self, sample: bool = False, cache_video: bool = True, seed: int = 0,
               history: int | None = None) -> "VideoConditionedPolicy":
        """The executable policy, in eval mode (no dropout): encoder + action head only (``sample``,
        ``cache_video``, ``seed``: see :class:`VideoConditionedPolicy`).

        ``history``: the observations it keeps, at most the training window (``None``: the window).
        The trunks are causal along the window, so a history of ``n`` is what training read at a
        window's position ``n - 1``, which the BC loss covers with ``method.positions: all`` (the
        default) and not with ``last``. C-BeT executes its Kitchen policies with 3 observations of the
        10 it trains on.
        """
        window = self.config.window
        if history is None:
            history = window
        if isinstance(history, bool) or not isinstance(history, int) or not 1 <= history <= window:
            raise ValueError(f"history must be a number of observations from 1 to the training window {window}, "
                             f"got {history!r}")
        return VideoConditionedPolicy(self.encoder.module, self.action_head, history, sample=sample,
                                      cache_video=cache_video, seed=seed).eval()


def make_policy(
    backbone: str = "gpt",
    dataset=None,
    *,
    kmeans: ActionKMeans | None = None,
    **config,
) -> PolicyParts:
    """Build the encoder, prior, action and skill heads of ``backbone``.

    Args:
        backbone: ``"gpt"`` (WL-DM / V-BET), ``"dt"``, ``"vima"`` or ``"vip"``.
        dataset: a :class:`~wldm.data.DemoDataset`; gives ``obs_dim``, ``act_dim`` and
            the k-means (otherwise pass ``kmeans`` and the sizes) and, with ``standardise_obs``,
            its training split's observation statistics.
        **config: fields of :class:`PolicyConfig`.
    """
    if dataset is not None:
        kmeans = kmeans or dataset.kmeans
        config.setdefault("obs_dim", dataset.obs_dim)
        config.setdefault("act_dim", dataset.act_dim)
    if kmeans is None:
        raise ValueError("make_policy needs a dataset or a kmeans")
    cfg = PolicyConfig(backbone=backbone, **config)
    common = dict(
        obs_dim=cfg.obs_dim, act_dim=cfg.act_dim, frames=cfg.frames, frame_dim=cfg.frame_dim,
        image_size=cfg.image_size, hidden=cfg.hidden, layers=cfg.layers, heads=cfg.heads,
        repr_dim=cfg.repr_dim, max_window=max(cfg.window, 1), dropout=cfg.dropout, trunk_kwargs=cfg.trunk_kwargs,
        standardise_obs=cfg.standardise_obs,
    )
    encoder = VideoStateEncoder(
        backbone, deterministic=cfg.deterministic, max_video=max(cfg.video_frames, 1), **common
    )
    repr_dim = cfg.repr_dim or cfg.hidden
    state_dim = cfg.hidden if cfg.decoder_state else 0  # the encoder's state token
    parts = PolicyParts(
        config=cfg,
        kmeans=kmeans,
        encoder=EncoderModule(encoder, "demo", "repr"),
        action_head=BeTHead(repr_dim, kmeans, state_dim=state_dim),
    )
    if cfg.prior is not None:
        prior = VideoStateEncoder(
            backbone, sees_video=cfg.prior == "video", max_video=cfg.future_max + 1, **common
        )
        parts.prior = EncoderModule(prior, "future", "prior")
        parts.prior_action_head = BeTHead(repr_dim, kmeans, state_dim=state_dim)
    if cfg.skill_head:
        parts.skill_head = SkillHead(repr_dim, kmeans.n_clusters, cfg.skill_horizon, state_dim=state_dim)
    if cfg.standardise_obs and dataset is not None:  # (without a dataset: the statistics come with the weights)
        split = getattr(dataset, "train", None)
        if split is None or not hasattr(split, "observation_statistics"):
            raise ValueError(f"standardise_obs=True needs a dataset with a training split (a DemoDataset, whose "
                             f".train gives the observation statistics), got {type(dataset).__name__}; pass "
                             f"dataset=None and set_observation_statistics(mean, std) on the encoders, or "
                             f"standardise_obs=False")
        stats = split.observation_statistics()
        for module in (parts.encoder, parts.prior):
            if module is not None:
                module.module.set_observation_statistics(*stats)
    return parts


class VideoConditionedPolicy(TensorDictModuleBase):
    """The executable policy: ``td -> td`` writing ``"action"``, for TorchRL collectors.

    Keeps a rolling window of the last ``window`` observations (and actions, for the
    ``dt`` trunk) per batch element, cleared where ``"is_init"`` is set; conditions
    on ``("demo", "video")``/``("demo", "mask")``; uses the mean of ``h_v`` and the
    argmax bin, or with ``sample=True`` a bin drawn from its logits as C-BeT acts.

    Sampled bins depend only on the episode and the step: the draw of row ``i`` at step
    ``k`` of its episode is a hash of ``(episode_seed[i], k, seed)``, read from the env's
    ``"episode_seed"`` (:func:`~wldm.envs.make_env` writes it). Two evaluations of one
    checkpoint thus agree exactly, whatever the batch layout, backend or worker count.
    Without ``"episode_seed"`` the draws come from a generator seeded with ``seed``.

    With ``cache_video=True`` (default) the video is encoded once per episode, when
    ``"is_init"`` is set (:meth:`VideoStateEncoder.encode_video`), and each call computes
    only the newest step (:meth:`VideoStateEncoder.step`): the same actions as the full
    forward (``cache_video=False``) up to float rounding. The cache follows ``"is_init"``
    like the windows; without ``"is_init"`` every call is a first step.

    Its keys are remapped with :meth:`set_keys`, by the same names as the losses' (``observation``,
    ``video``, ``video_mask``, ``action``; and ``is_init``, ``episode_seed``): one remap,
    ``loss.set_keys(**remap)`` and ``policy.set_keys(**remap)``, changes training and execution together.
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys read and written by the policy.

        Attributes:
            observation: the newest observation ``[*B, obs_dim]``.
            video: the demonstration video ``[*B, L, *frame]``; video_mask: its valid frames ``[*B, L]``.
            action: written, ``[*B, act_dim]``.
            is_init: where episodes start (``InitTracker``); episode_seed: the episode's seed (sampled bins).
        """

        observation: NestedKey = "observation"
        video: NestedKey = ("demo", "video")
        video_mask: NestedKey = ("demo", "mask")
        action: NestedKey = "action"
        is_init: NestedKey = "is_init"
        episode_seed: NestedKey = "episode_seed"

    default_keys = _AcceptedKeys

    def __init__(self, encoder: VideoStateEncoder, action_head: BeTHead, window: int, sample: bool = False,
                 cache_video: bool = True, seed: int = 0) -> None:
        super().__init__()
        self.encoder, self.action_head = encoder, action_head
        self.window, self.sample, self.cache_video, self.seed = window, sample, cache_video, int(seed)
        self.tensor_keys = self._AcceptedKeys()
        self._steps: torch.Tensor | None = None  # [N] long: each row's step in its episode
        self._generator: torch.Generator | None = None  # draws without "episode_seed"
        self._video: TensorDict | None = None  # batch [N]: encoder.encode_video of each row's episode
        # rolling windows: observations [N, W, obs_dim] and actions [N, W, act_dim], or with
        # cache_video their tokens [N, W, hidden] (each step is tokenized once); valid steps [N, W]
        self._obs: torch.Tensor | None = None
        self._act: torch.Tensor | None = None
        self._mask: torch.Tensor | None = None

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [k.observation, k.video, k.video_mask, k.is_init, k.episode_seed]

    @property
    def out_keys(self) -> list[NestedKey]:
        return [self.tensor_keys.action]

    def set_keys(self, **keys: NestedKey) -> "VideoConditionedPolicy":
        """Read and write other keys (the fields of ``_AcceptedKeys``); returns the policy."""
        unknown = set(keys) - set(self._AcceptedKeys.__dataclass_fields__)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not keys of the policy; "
                             f"expected some of {list(self._AcceptedKeys.__dataclass_fields__)}")
        self.tensor_keys = replace(self.tensor_keys, **keys)
        return self

    def reset(self) -> None:
        """Forget every rolling window."""
        self._obs = self._act = self._mask = self._video = self._steps = None
        self._generator = None

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        batch = tensordict.batch_size
        obs = tensordict.get(k.observation).reshape(-1, tensordict.get(k.observation).shape[-1])
        N, device = obs.shape[0], obs.device
        is_init = tensordict.get(k.is_init, None)
        is_init = torch.ones(N, dtype=torch.bool, device=device) if is_init is None else is_init.reshape(N)
        if self._mask is None or self._mask.shape[0] != N:
            self.reset()
            is_init = torch.ones_like(is_init)
        starts = is_init if bool(is_init.any()) else None  # rows whose windows restart
        # shift left, the newest step at the end (as the training windows)
        self._mask = self._push(self._mask, torch.ones(N, dtype=torch.bool, device=device), starts)
        video = tensordict.get(k.video, None)
        video_mask = tensordict.get(k.video_mask, None)
        if video is not None:
            video = video.reshape(N, *video.shape[len(batch) :])
            video_mask = video_mask.reshape(N, -1)
        uses_actions = self.encoder.uses_actions
        if self.cache_video:
            if starts is not None:  # (every row starts on the first call)
                self._update_video_cache(video, video_mask, starts, N)
            obs_tok = self.encoder.obs_tokenizer(obs)  # [N, H]
            self._obs = self._push(self._obs, obs_tok, starts)  # token windows [N, W, H]
            if uses_actions:
                self._act = self._push(self._act, torch.zeros_like(obs_tok), starts)  # a_t: unseen by o_t
            features = self.encoder.step_features(self._video, self._obs, self._mask, self._act)  # [N, H]
            loc = self.encoder.head.mean(features)  # [N, D]
            state = obs_tok if self.action_head.state_dim else None  # [N, H]
        else:
            self._obs = self._push(self._obs, obs, starts)  # [N, W, obs_dim]
            self._act = self._push(self._act, obs.new_zeros(N, self.action_head.act_dim), starts)  # [N, W, act_dim]
            loc = self.encoder(self._obs, self._mask, video, video_mask, self._act)[0][:, -1]
            state = decoder_state(self.encoder, self.action_head, obs)  # [N, H] or None
        uniform = self._uniform(tensordict.get(k.episode_seed, None), starts, N, device) if self.sample else None
        action = self.action_head.act(loc, sample=self.sample, uniform=uniform, state=state)  # [N, A]
        if not self.cache_video:
            self._act[:, -1] = action
        elif uses_actions:
            self._act[:, -1] = self.encoder.action_tokenizer(action)
        tensordict.set(k.action, action.reshape(*batch, -1).clamp(-1.0, 1.0))
        return tensordict

    def _uniform(self, episode_seed: torch.Tensor | None, starts: torch.Tensor | None, N: int,
                 device: torch.device) -> torch.Tensor:
        """``[N]`` uniforms in ``[0, 1)`` for this step's bin draws: a hash of each row's episode seed and
        step (:func:`episode_uniform`), or the policy's own generator where the env writes no seed."""
        steps = self._steps if self._steps is not None else torch.zeros(N, dtype=torch.long)
        if starts is not None:
            steps = steps.masked_fill(starts.cpu(), 0)
        self._steps = steps + 1
        if episode_seed is None:
            if self._generator is None:
                self._generator = torch.Generator().manual_seed(self.seed)
            return torch.rand(N, generator=self._generator).to(device)
        return episode_uniform(episode_seed.reshape(N).cpu(), steps, self.seed).to(device)

    def _push(self, window: torch.Tensor | None, new: torch.Tensor, starts: torch.Tensor | None) -> torch.Tensor:
        """``window`` ``[N, W, *]`` shifted left by one with ``new`` ``[N, *]`` at the end; the rows in
        ``starts`` (bool ``[N]``) are cleared first (zeros, ``False``), so their earlier steps are padding."""
        if window is None:
            window = new.new_zeros(new.shape[0], self.window, *new.shape[1:])
        elif starts is not None:
            window = window.masked_fill(starts.view(-1, *[1] * (window.dim() - 1)), 0)
        return torch.cat([window[:, 1:], new[:, None]], 1)

    def _update_video_cache(self, video, video_mask, starts: torch.Tensor, N: int) -> None:
        """Encode the videos of the rows that start an episode (``starts`` ``[N]`` bool; all rows at first)."""
        if self._video is None or bool(starts.all()):
            self._video = self.encoder.encode_video(video, video_mask, N, self.window)
        else:
            rows = starts.nonzero().squeeze(-1)
            self._video[rows] = self.encoder.encode_video(
                None if video is None else video[rows], None if video_mask is None else video_mask[rows], len(rows),
                self.window,
            )


def episode_uniform(episode_seed: torch.Tensor, step: torch.Tensor, seed: int = 0) -> torch.Tensor:
    """Uniforms in ``[0, 1)`` (float64 ``[N]``), one per ``(episode_seed[i], step[i], seed)``: the SplitMix64
    finaliser of their combination (arithmetic modulo 2^64), so equal inputs give equal draws wherever they run."""
    z = (episode_seed.numpy().astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
         + step.numpy().astype(np.uint64) * np.uint64(0xBF58476D1CE4E5B9)
         + np.uint64((int(seed) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF))
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = (z ^ (z >> np.uint64(31))) >> np.uint64(11)  # the top 53 bits
    return torch.from_numpy(z.astype(np.float64) / float(1 << 53))
