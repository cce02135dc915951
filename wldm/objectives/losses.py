"""The WL-DM objective and the baselines' losses, as ``torchrl.objectives.LossModule``s.

Every loss reads its inputs through configurable keys (``loss.set_keys(...)``) and
returns a TensorDict whose ``loss_*`` entries sum to the training loss; the other
entries are detached diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from wldm.data.windows import IGNORE_INDEX
from wldm.modules.heads import BeTHead, SkillHead, decoder_state
from wldm.objectives.registry import register_loss
from wldm.objectives.schedules import ScheduleLike, as_schedule
from wldm.objectives.sharding import BatchShard, Reduction, reduce_loss, reduce_masked, rsample


def gaussian_kl(loc_q, scale_q, loc_p, scale_p) -> torch.Tensor:
    """``KL(N(loc_q, scale_q) || N(loc_p, scale_p))`` per dimension (diagonal Gaussians)."""
    var_q, var_p = scale_q.pow(2), scale_p.pow(2)
    return torch.log(scale_p / scale_q) + (var_q + (loc_q - loc_p).pow(2)) / (2 * var_p) - 0.5


def _distinct(ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(first [U], inverse [B])``: a row holding each distinct id, and each row's distinct id."""
    _, inverse = torch.unique(ids, return_inverse=True)
    rows = torch.arange(ids.shape[0], device=ids.device)
    first = torch.full((int(inverse.max()) + 1,), ids.shape[0], dtype=torch.long, device=ids.device)
    return first.scatter_reduce(0, inverse, rows, "amin"), inverse


@register_loss("bc")
class VideoBCLoss(LossModule):
    """Behaviour cloning of a video-conditioned policy with the BeT action head (V-BET, V-DT, VIMA).

    Args:
        encoder: ``TensorDictModule`` around a :class:`~wldm.modules.VideoStateEncoder`.
        action_head: the :class:`~wldm.modules.BeTHead`.
        focal_gamma: focal-loss exponent of the bin classification (0: cross-entropy; C-BeT: 2).
        offset_loss_scale: C-BeT's weight of the offset regression, which is the squared error of
            the true bin's offset averaged over action dimensions (C-BeT: 1000; see
            :meth:`~wldm.modules.BeTHead.loss`).
        positions: the window steps that carry the BC loss: ``"all"``, the ``"last"``, or an ``int`` ``k``,
            the last ``k`` (every step of a window of ``k``; the labels per batch of a ``k``-step window
            while the trunk sees a longer history).
        reduction: ``"mean"`` | ``"sum"`` | ``"none"``.
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys read by the loss.

        Attributes:
            observation: window of observations ``[B, W, obs_dim]``.
            action: window of expert actions ``[B, W, act_dim]`` (the targets).
            past_action: the window's action history, for trunks that read one (``dt``, ``vima``):
                ``None`` (the default): the ``action`` key, the labels; ``"executed_action"``: what the expert executed,
                the actions that led to the window's states, where the labels are clean
                (``expert.clean_labels=true``).
            mask: valid window steps ``[B, W]``.
            video: the conditioning demonstration video ``[B, L, *frame]``.
            video_mask: its valid frames ``[B, L]``.
            video_id: optional ``[B]`` long: rows with equal ids hold the same video; when the
                batch has it, each distinct video is encoded once (``WindowSpec.per_video``).
        """

        observation: NestedKey = "observation"
        action: NestedKey = "action"
        past_action: NestedKey | None = None
        mask: NestedKey = "mask"
        video: NestedKey = ("demo", "video")
        video_mask: NestedKey = ("demo", "mask")
        video_id: NestedKey = ("demo", "id")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    _out_keys = ["loss_bc", "bin_accuracy", "offset_mse"]
    _shard: BatchShard | None = None

    def __init__(
        self,
        encoder: TensorDictModule,
        action_head: BeTHead,
        *,
        focal_gamma: float = 2.0,
        offset_loss_scale: float = 1000.0,
        positions: Literal["all", "last"] | int = "all",
        reduction: Reduction = "mean",
    ) -> None:
        super().__init__()
        if reduction not in ("mean", "sum", "none"):
            raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")
        if positions not in ("all", "last") and not (type(positions) is int and positions >= 1):
            raise ValueError(f"positions must be 'all', 'last' or a number of last window steps >= 1, got {positions!r}")
        self.encoder = encoder
        self.action_head = action_head
        self.focal_gamma, self.offset_loss_scale = focal_gamma, offset_loss_scale
        self.positions, self.reduction = positions, reduction

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        keys = [k.observation, k.action, k.mask, k.video, k.video_mask]
        return keys + ([k.past_action] if k.past_action not in (None, k.action) else [])

    @property
    def out_keys(self) -> list[str]:
        return list(self._out_keys)

    def set_shard(self, offset: int | None, total: int | None = None) -> None:
        """Data parallelism: this process holds rows ``offset .. offset + B`` of a global batch of ``total``.

        Then ``reduction="mean"`` losses are means over the *global* batch and the reparameterisation
        noise is the global batch's, sliced (:mod:`wldm.objectives.sharding`), so N processes train exactly
        as one. ``set_shard(None)`` goes back to a single process.
        """
        self._shard = None if offset is None else BatchShard(int(offset), int(total))

    # -- pieces shared by the subclasses -------------------------------------------
    def _encode(self, module: TensorDictModule, td: TensorDictBase, video_key, mask_key):
        """``(loc, scale)`` of ``module`` (an :class:`~wldm.modules.EncoderModule`) on the batch ``td``, read
        through this loss's keys into the module's own (``module.input_keys``) and back from its ``out_keys``."""
        k = self.tensor_keys
        keys = module.input_keys  # the encoder's argument -> the module's key
        inputs = {keys["observation"]: td.get(k.observation), keys["mask"]: td.get(k.mask)}
        if "action" in keys:
            inputs[keys["action"]] = td.get(k.action if k.past_action is None else k.past_action)
        if "video" in keys:
            video, video_mask = td.get(video_key), td.get(mask_key)
            ids = td.get(k.video_id, None) if video_key == k.video else None
            if ids is not None and not torch.compiler.is_compiling():  # one encoding per distinct video
                # (not under torch.compile: the number of distinct videos is data-dependent)
                first, inputs[keys["video_index"]] = _distinct(ids)
                video, video_mask = video.index_select(0, first), video_mask.index_select(0, first)
            inputs |= {keys["video"]: video, keys["video_mask"]: video_mask}
        out = module(TensorDict(inputs, batch_size=[]))  # (no batch size: the videos may be fewer than B)
        return tuple(out.get(key) for key in module.out_keys)

    def _reduce_loss(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` reduced over ``mask`` with ``self.reduction``; under :meth:`set_shard` a mean over the global batch."""
        return reduce_loss(x, mask, self.reduction, self._shard)

    def _rsample(self, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """``loc + scale * eps``; under :meth:`set_shard` ``eps`` is this shard's rows of the global batch's noise."""
        return rsample(loc, scale, self._shard)

    def _position_mask(self, mask: torch.Tensor, positions: str | int) -> torch.Tensor:
        """The steps of ``mask`` ``[B, W]`` that ``positions`` keeps (windows are left-padded: the last is ``t``)."""
        if positions == "all":
            return mask
        k = 1 if positions == "last" else positions
        kept = torch.zeros_like(mask)
        kept[:, -k:] = mask[:, -k:]
        return kept

    def _state(self, module: TensorDictModule, td: TensorDictBase, head) -> torch.Tensor | None:
        """:func:`~wldm.modules.heads.decoder_state` of ``module``'s encoder on the window ``[B, W, hidden]``."""
        return decoder_state(module.module, head, td.get(self.tensor_keys.observation))

    def _bc(self, head: BeTHead, h: torch.Tensor, action: torch.Tensor, mask: torch.Tensor,
            state: torch.Tensor | None = None):
        """``(loss, bin accuracy, offset MSE)``: the BeT loss of ``head`` on ``h`` (and ``state``, for a head
        that reads it) over the ``mask``ed steps, with the accuracy of its argmax bin and its true bin's
        offset error (both detached diagnostics)."""
        logits, offsets = head(h, state)
        focal, offset_error, bins = head.loss_terms(logits, offsets, action, self.focal_gamma)
        per_step = focal + self.offset_loss_scale * offset_error
        accuracy = ((logits.argmax(-1) == bins) & mask).sum() / mask.sum().clamp_min(1)
        return self._reduce_loss(per_step, mask), accuracy.detach(), reduce_masked(offset_error, mask, "mean").detach()

    def _representation(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        k = self.tensor_keys
        loc, scale = self._encode(self.encoder, td, k.video, k.video_mask)
        return loc, scale, self._rsample(loc, scale)

    def _check_inputs(self, tensordict: TensorDictBase) -> None:
        missing = [key for key in self.in_keys if tensordict.get(key, None) is None]
        if missing:
            raise KeyError(f"{type(self).__name__} reads {missing}, which the batch lacks "
                           f"(its keys: loss.tensor_keys; remap them with loss.set_keys)")

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        self._check_inputs(tensordict)
        k = self.tensor_keys
        mask = self._position_mask(tensordict.get(k.mask), self.positions)
        _, _, h = self._representation(tensordict)
        loss_bc, acc, offset_mse = self._bc(self.action_head, h, tensordict.get(k.action), mask,
                                            self._state(self.encoder, tensordict, self.action_head))
        return TensorDict({"loss_bc": loss_bc, "bin_accuracy": acc, "offset_mse": offset_mse}, batch_size=[])


@register_loss("wldm")
class WLDMLoss(VideoBCLoss):
    """Watch-Less-Do-More: BC plus an information bottleneck on the video representation.

    - ``loss_bc``: BeT loss of ``f_theta`` on ``h_v ~ g_phi(h | s, v)`` (Eq. 1).
    - ``loss_prior_bc``: BeT loss of the prior's own head on ``h ~ g_prior(h | s, f_t..f_{t+L})``.
    - ``loss_mi_minus``: ``alpha1 * KL(g_phi || g_prior)`` (Eq. 5), into both encoders.
    - ``loss_mi_plus``: ``alpha2 * CE(f_psi(h_v), x_t..x_{t+M-1})`` (Eq. 6), into the
      encoder and the skill head only.

    Ablations are options: ``mi_plus=False`` (w/o MI+), ``mi_minus=False`` (w/o MI-;
    the prior is then unused), and a prior built with ``prior="state_only"`` (w ∅).

    Args:
        encoder, action_head: ``g_phi`` and ``f_theta``.
        prior, prior_action_head: ``g_prior`` (a ``TensorDictModule``) and its BeT head.
        skill_head: ``f_psi``.
        alpha1, alpha2: numbers or schedules over epochs (see :mod:`wldm.objectives.schedules`);
            :meth:`set_epoch` moves them.
        kl_reduction: how the KL's ``D`` dimensions of ``h_v`` enter ``loss_mi_minus``: ``"sum"``
            (default), the KL of the two diagonal Gaussians; or ``"mean"``, its mean over the
            dimensions, as ``kl_divergence(q, p).mean()`` over a ``[B, D]`` batch gives. The paper
            writes ``D_KL`` and does not say which its code computes; ``"mean"`` weighs the KL
            ``1 / D`` as much, so ``alpha1`` under ``"mean"`` equals ``alpha1 / D`` under ``"sum"``.
            The logged ``kl`` is the sum either way.
        ib_positions: window steps carrying the prior BC and the KL: the ``"last"`` (default), or
            ``"all"``. The paper defines the prior's segment for the state it conditions:
            "a future video segment ``ṽ_cur = (f_t, f_{t+1}, ..., f_{t+L})`` for state ``s_t``"
            (Sec. 4.3), and Algorithm 1 samples one ``(s_t, a_t*, v)``, builds ``v_cur`` for it
            (line 6) and updates the prior "by Equation (1) with ``(s_t, a_t*, v_cur)``" and
            both encoders "by Equation (5) with ``(s_t, v, v_cur)``" (lines 9-10). A window holds
            one segment, ``f_t..f_{t+L}`` of its last step ``t`` (``("future", "video")``), so
            only the last position is the ``s_t`` of its segment; with ``"all"`` the earlier
            positions ``j < t`` are tied to a segment that starts ``t - j`` steps after them.
        Other args as :class:`VideoBCLoss`.
    """

    @dataclass
    class _AcceptedKeys(VideoBCLoss._AcceptedKeys):
        """Tensordict keys read by the loss (those of :class:`VideoBCLoss`, plus).

        Attributes:
            future_video: the current segment ``f_t..f_{t+L}`` ``[B, F, *frame]``.
            future_mask: its valid frames ``[B, F]``.
            skill_target: cluster ids of the next ``M`` actions ``[B, M_max]`` (-100 padding).
            skill_target_mask: valid targets ``[B, M_max]``.
        """

        future_video: NestedKey = ("future", "video")
        future_mask: NestedKey = ("future", "mask")
        skill_target: NestedKey = ("skill", "target")
        skill_target_mask: NestedKey = ("skill", "target_mask")

    default_keys = _AcceptedKeys
    _out_keys = [
        "loss_bc", "loss_prior_bc", "loss_mi_minus", "loss_mi_plus",
        "alpha1", "alpha2", "kl", "kl_per_dim", "skill_ce", "skill_accuracy", "bin_accuracy", "prior_bin_accuracy",
        "offset_mse",
    ]

    def __init__(
        self,
        encoder: TensorDictModule,
        action_head: BeTHead,
        prior: TensorDictModule | None = None,
        prior_action_head: BeTHead | None = None,
        skill_head: SkillHead | None = None,
        *,
        alpha1: ScheduleLike = 1e-3,
        alpha2: ScheduleLike = 10.0,
        mi_minus: bool = True,
        mi_plus: bool = True,
        kl_reduction: Literal["sum", "mean"] = "sum",
        ib_positions: Literal["all", "last"] = "last",
        **kwargs,
    ) -> None:
        super().__init__(encoder, action_head, **kwargs)
        if mi_minus and (prior is None or prior_action_head is None):
            raise ValueError("mi_minus=True needs a prior encoder and its action head")
        if mi_plus and skill_head is None:
            raise ValueError("mi_plus=True needs a skill head")
        if encoder.module.head.deterministic:
            raise ValueError("WL-DM needs a stochastic representation head (deterministic=False)")
        if ib_positions not in ("all", "last"):
            raise ValueError(f"ib_positions must be 'all' or 'last', got {ib_positions!r}")
        if kl_reduction not in ("sum", "mean"):
            raise ValueError(f"kl_reduction must be 'sum' or 'mean', got {kl_reduction!r}")
        self.kl_reduction = kl_reduction
        self.prior = prior if mi_minus else None
        self.prior_action_head = prior_action_head if mi_minus else None
        self.skill_head = skill_head if mi_plus else None
        self.mi_minus, self.mi_plus, self.ib_positions = mi_minus, mi_plus, ib_positions
        self.alpha1_schedule, self.alpha2_schedule = as_schedule(alpha1), as_schedule(alpha2)
        self.register_buffer("epoch", torch.zeros(()))

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        keys = super().in_keys
        if self.mi_minus and self.prior.module.sees_video:
            keys += [k.future_video, k.future_mask]
        if self.mi_plus:
            keys += [k.skill_target, k.skill_target_mask]
        return keys

    def set_epoch(self, epoch: float) -> None:
        """Move the alpha schedules to ``epoch`` (fractional epochs allowed)."""
        self.epoch.fill_(float(epoch))

    @property
    def alpha1(self) -> float:
        return self.alpha1_schedule(float(self.epoch))

    @property
    def alpha2(self) -> float:
        return self.alpha2_schedule(float(self.epoch))

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        self._check_inputs(tensordict)
        k = self.tensor_keys
        window_mask = tensordict.get(k.mask)
        action = tensordict.get(k.action)
        bc_mask = self._position_mask(window_mask, self.positions)
        loc, scale, h = self._representation(tensordict)  # [B, W, D]
        state = self._state(self.encoder, tensordict, self.action_head)  # [B, W, hidden] or None
        loss_bc, bin_acc, offset_mse = self._bc(self.action_head, h, action, bc_mask, state)
        out = {"loss_bc": loss_bc, "bin_accuracy": bin_acc, "offset_mse": offset_mse}
        alpha1, alpha2 = self.alpha1, self.alpha2
        zero = loss_bc.new_zeros(())

        if self.mi_minus:
            ib_mask = self._position_mask(window_mask, self.ib_positions)
            p_loc, p_scale = self._encode(self.prior, tensordict, k.future_video, k.future_mask)
            loss_prior_bc, prior_acc, _ = self._bc(self.prior_action_head, self._rsample(p_loc, p_scale), action,
                                                   ib_mask, self._state(self.prior, tensordict, self.prior_action_head))
            kl_dims = gaussian_kl(loc, scale, p_loc, p_scale)  # [B, W, D]
            kl = kl_dims.sum(-1)  # [B, W]
            weighed = kl if self.kl_reduction == "sum" else kl / kl_dims.shape[-1]  # [B, W]
            valid = ib_mask[..., None].to(kl_dims.dtype)
            out |= {
                "loss_prior_bc": loss_prior_bc,
                "loss_mi_minus": alpha1 * self._reduce_loss(weighed, ib_mask),
                "kl": (reduce_masked(kl, ib_mask, "mean")).detach(),
                "kl_per_dim": ((kl_dims * valid).sum((0, 1)) / valid.sum().clamp_min(1)).detach(),
                "prior_bin_accuracy": prior_acc,
            }
        else:
            out |= {"loss_prior_bc": zero, "loss_mi_minus": zero}

        if self.mi_plus:
            targets = tensordict.get(k.skill_target)  # [B, M]
            t_mask = tensordict.get(k.skill_target_mask) & (targets != IGNORE_INDEX)
            skill_state = decoder_state(self.encoder.module, self.skill_head, tensordict.get(k.observation)[:, -1])
            logits = self.skill_head(h[:, -1], skill_state)  # [B, M, K] from h_v at the anchor t
            M = min(logits.shape[1], targets.shape[1])
            logits, targets, t_mask = logits[:, :M], targets[:, :M], t_mask[:, :M]
            ce = F.cross_entropy(logits.transpose(1, 2), targets.clamp_min(0), reduction="none")  # [B, M]
            acc = ((logits.argmax(-1) == targets) & t_mask).sum() / t_mask.sum().clamp_min(1)
            out |= {
                "loss_mi_plus": alpha2 * self._reduce_loss(ce, t_mask),
                "skill_ce": reduce_masked(ce, t_mask, "mean").detach(),
                "skill_accuracy": acc.detach(),
            }
        else:
            out["loss_mi_plus"] = zero
        out["alpha1"] = torch.tensor(alpha1)
        out["alpha2"] = torch.tensor(alpha2)
        return TensorDict(out, batch_size=[])
