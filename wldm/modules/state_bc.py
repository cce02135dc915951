"""The state-only behaviour-cloning floor: an MLP over the last few observations and the demanded task order.

It sees no video. It is told the order of tasks as task ids (what a video would have to
convey), so on the training combinations it is the easiest possible imitation problem of
the data: if it cannot complete the first task there, the demonstrations are the problem,
not the video conditioning.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from wldm.modules.heads import BeTHead
from wldm.modules.tokenizers import STD_FLOOR


class StateBCNet(nn.Module):
    """``(observations [*B, K, obs_dim], order [*B, N]) -> features [*B, hidden]``.

    Observations are standardised by the training data's statistics (buffers); the order is
    one-hot per position (``N x n_tasks``).

    Args:
        obs_dim: observation size.
        n_tasks: tasks of the suite (the one-hot width per position).
        combo_length: tasks per combination ``N``.
        history: observations ``K`` per input (the newest last).
        hidden: MLP width; layers: hidden layers.
        obs_mean, obs_std: ``[obs_dim]`` standardisation of observations.
    """

    def __init__(self, obs_dim: int, n_tasks: int, combo_length: int, history: int = 4, hidden: int = 256,
                 layers: int = 2, obs_mean: torch.Tensor | None = None, obs_std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.obs_dim, self.n_tasks, self.combo_length, self.history = obs_dim, n_tasks, combo_length, history
        self.register_buffer("obs_mean", torch.zeros(obs_dim) if obs_mean is None else obs_mean.float().clone())
        self.register_buffer("obs_std", torch.ones(obs_dim) if obs_std is None else obs_std.float().clamp_min(STD_FLOOR))
        width = history * obs_dim + combo_length * n_tasks
        mlp: list[nn.Module] = []
        for _ in range(layers):
            mlp += [nn.Linear(width, hidden), nn.GELU()]
            width = hidden
        self.mlp = nn.Sequential(*mlp)
        self.hidden = hidden

    def forward(self, observations: torch.Tensor, order: torch.Tensor) -> torch.Tensor:
        if observations.shape[-2:] != (self.history, self.obs_dim):
            raise ValueError(f"observations must be [*B, {self.history}, {self.obs_dim}], got {list(observations.shape)}")
        x = ((observations - self.obs_mean) / self.obs_std).flatten(-2)  # [*B, K * obs_dim]
        onehot = F.one_hot(order.long(), self.n_tasks).to(x.dtype).flatten(-2)  # [*B, N * n_tasks]
        return self.mlp(torch.cat([x, onehot], -1))


class StateBCPolicy(TensorDictModuleBase):
    """The floor as a TorchRL policy: ``td -> td`` writing ``"action"`` from ``"observation"`` and ``"task_order"``.

    Keeps the last ``history`` observations per batch element, restarted where ``"is_init"``
    is set; at an episode's start the first observation fills the history (as in training).
    Acts with the argmax bin.
    """

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"
        task_order: NestedKey = "task_order"
        is_init: NestedKey = "is_init"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys

    def __init__(self, net: StateBCNet, action_head: BeTHead) -> None:
        super().__init__()
        self.net, self.action_head = net, action_head
        self.tensor_keys = self._AcceptedKeys()
        self._history: torch.Tensor | None = None  # [N, K, obs_dim]

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [k.observation, k.task_order, k.is_init]

    @property
    def out_keys(self) -> list[NestedKey]:
        return [self.tensor_keys.action]

    def set_keys(self, **keys: NestedKey) -> StateBCPolicy:
        """Read and write other keys (the fields of ``_AcceptedKeys``); returns the policy."""
        self.tensor_keys = replace(self.tensor_keys, **keys)
        return self

    def reset(self) -> None:
        """Forget every history."""
        self._history = None

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        batch = tensordict.batch_size
        obs = tensordict.get(k.observation).reshape(-1, self.net.obs_dim)  # [N, obs_dim]
        order = tensordict.get(k.task_order).reshape(obs.shape[0], -1)  # [N, combo_length]
        is_init = tensordict.get(k.is_init, None)
        n = obs.shape[0]
        starts = torch.ones(n, dtype=torch.bool) if is_init is None else is_init.reshape(n).cpu()
        if self._history is None or self._history.shape[0] != n:
            self._history = obs[:, None].expand(n, self.net.history, -1).clone()
            starts = torch.zeros(n, dtype=torch.bool)
        else:
            self._history = torch.cat([self._history[:, 1:], obs[:, None]], 1)
        if bool(starts.any()):
            self._history[starts] = obs[starts][:, None].expand(-1, self.net.history, -1)
        action = self.action_head.act(self.net(self._history, order))  # [N, A]
        tensordict.set(k.action, action.reshape(*batch, -1).clamp(-1.0, 1.0))
        return tensordict
