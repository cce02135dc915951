"""The ViP baseline's loss: behaviour cloning plus a contrastive (InfoNCE) loss on the video embedding."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey

from wldm.modules.heads import BeTHead
from wldm.objectives.losses import VideoBCLoss
from wldm.objectives.registry import register_loss


@register_loss("vip")
class ViPLoss(VideoBCLoss):
    """ViP baseline: BC plus an unsupervised contrastive (InfoNCE) loss on the video embedding.

    Two views of each conditioning video keep random subsets of its frames; the views
    of one video are positives, those of other demonstrations negatives (windows of
    the same demonstration, by ``("meta", "episode")``, are not used as negatives).

    Args:
        contrastive_weight: weight of ``loss_contrastive``.
        temperature: InfoNCE temperature.
        keep: fraction of frames each view keeps.
        Other args as :class:`VideoBCLoss`; the encoder's trunk must be ``"vip"``.
    """

    @dataclass
    class _AcceptedKeys(VideoBCLoss._AcceptedKeys):
        """Keys of :class:`VideoBCLoss`, plus ``episode``: demonstration id ``[B]`` (optional)."""

        episode: NestedKey = ("meta", "episode")

    default_keys = _AcceptedKeys
    _out_keys = ["loss_bc", "loss_contrastive", "bin_accuracy", "offset_mse", "contrastive_accuracy"]

    def __init__(
        self,
        encoder: TensorDictModule,
        action_head: BeTHead,
        *,
        contrastive_weight: float = 0.1,
        temperature: float = 0.1,
        keep: float = 0.6,
        **kwargs,
    ) -> None:
        super().__init__(encoder, action_head, **kwargs)
        if not hasattr(encoder.module.trunk, "embed"):
            raise ValueError("ViPLoss needs the 'vip' trunk")
        self.contrastive_weight, self.temperature, self.keep = contrastive_weight, temperature, keep

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        k = self.tensor_keys
        video, video_mask = tensordict.get(k.video), tensordict.get(k.video_mask)
        enc = self.encoder.module
        views = []
        for _ in range(2):
            keep = (torch.rand(video_mask.shape, device=video_mask.device) < self.keep) & video_mask
            keep[~keep.any(-1)] = video_mask[~keep.any(-1)]  # never an empty view
            views.append(F.normalize(enc.video_embedding(video, keep), dim=-1))
        logits = views[0] @ views[1].T / self.temperature  # [B, B]
        episode = tensordict.get(k.episode, None)
        if episode is not None:
            same = episode[:, None] == episode[None, :]
            logits = logits.masked_fill(same & ~torch.eye(len(episode), dtype=torch.bool, device=logits.device), -1e9)
        target = torch.arange(logits.shape[0], device=logits.device)
        nce = 0.5 * (F.cross_entropy(logits, target, reduction="none") + F.cross_entropy(logits.T, target, reduction="none"))
        ones = torch.ones_like(nce, dtype=torch.bool)
        # (under DDP a mean over the global batch, as every loss term; the negatives are this shard's videos)
        out["loss_contrastive"] = self.contrastive_weight * self._reduce_loss(nce, ones)
        out["contrastive_accuracy"] = (logits.argmax(-1) == target).float().mean().detach()
        return out
