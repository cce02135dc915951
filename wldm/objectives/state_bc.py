"""Behaviour cloning of the state-only floor (:class:`~wldm.modules.state_bc.StateBCNet`), as a ``LossModule``."""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from wldm.modules.heads import BeTHead
from wldm.modules.state_bc import StateBCNet


class StateBCLoss(LossModule):
    """C-BeT's BeT loss of the floor: ``focal(gamma) + offset_loss_scale x`` the offset MSE (see :meth:`BeTHead.loss`).

    Reads ``"observation"`` ``[B, K, obs_dim]`` (the last ``K`` observations, newest last),
    ``"task_order"`` ``[B, N]`` and ``"action"`` ``[B, A]``; writes ``loss_bc`` and the
    detached ``bin_accuracy`` and ``offset_mse``.
    """

    @dataclass
    class _AcceptedKeys:
        observation: NestedKey = "observation"
        task_order: NestedKey = "task_order"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys

    def __init__(self, net: StateBCNet, action_head: BeTHead, focal_gamma: float = 2.0,
                 offset_loss_scale: float = 1000.0) -> None:
        super().__init__()
        self.net, self.action_head = net, action_head
        self.focal_gamma, self.offset_loss_scale = focal_gamma, offset_loss_scale

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        k = self.tensor_keys
        logits, offsets = self.action_head(self.net(tensordict.get(k.observation), tensordict.get(k.task_order)))
        focal, offset_error, bins = self.action_head.loss_terms(logits, offsets, tensordict.get(k.action),
                                                                self.focal_gamma)
        loss = (focal + self.offset_loss_scale * offset_error).mean()
        return TensorDict(
            {"loss_bc": loss, "bin_accuracy": (logits.argmax(-1) == bins).float().mean().detach(),
             "offset_mse": offset_error.mean().detach()},
            batch_size=[],
        )
