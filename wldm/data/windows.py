"""Seeded sampling of training windows from demonstrations on disk.

For an anchor step ``t`` of a demonstration of length ``T`` a sample holds (batch ``[B]``)::

    "observation"          [B, W, obs_dim]   o_{t-W+1} .. o_t  (left-padded with zeros)
    "action"               [B, W, act_dim]   a_{t-W+1} .. a_t
    "executed_action"      [B, W, act_dim]   what the expert executed, where its labels are clean (else absent)
    "mask"                 [B, W]  bool      valid window steps
    ("skill", "cluster")   [B, W]  long      k-means id of each window action (-100 padding)
    "current_task"         [B, W]  long      ground-truth task (diagnostics only)
    ("demo", "video")      [B, Lv, *frame]   the whole demonstration, Lv frames spread evenly
    ("demo", "mask")       [B, Lv] bool
    ("demo", "tasks")      [B, N]  long      the demonstration's task ids (diagnostics only)
    ("demo", "id")         [B]     long      which demonstration the video is (equal ids, equal videos)
    ("future", "video")    [B, F, *frame]    f_t .. f_{t+L}, L ~ U[L_min, L_max], F = L_max + 1
    ("future", "mask")     [B, F]  bool      (also False past the demonstration's end)
    ("skill", "target")    [B, M_max] long   x_t .. x_{t+M-1}, M ~ U[M_min, M_max] (-100 padding)
    ("skill", "target_mask") [B, M_max] bool
    ("meta", "episode"), ("meta", "t")  [B]  where the anchor is

Frames are the state observations (``frames="state"``), the rendered pixels, or (``frames="task"``) the
one-hot of the task each step belongs to: the demonstration's order and segmentation without its states,
an oracle video that tells a policy what the state-only floor is told.
Anchors run over every step of the split once per epoch, in a seeded random order.
With ``WindowSpec.per_video = K > 1`` that order is made of groups of up to ``K``
anchors of one demonstration (random within it; groups in random order), so a batch
of ``B`` windows holds about ``B / K`` distinct videos, which the losses encode once
each (exact: the video tokens of the causal trunks do not depend on the window).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch
from tensordict import TensorDict

from wldm.video import subsample_indices

IGNORE_INDEX = -100  # padding of class targets, as torch's cross-entropy ignores it
FRAME_KINDS = ("state", "pixels", "task")  # what a video frame is (see the module docstring)


def task_frames(current_task: torch.Tensor, n_tasks: int) -> torch.Tensor:
    """``[N] long`` task ids -> ``[N, n_tasks]`` float32 one-hot frames (``frames="task"``)."""
    if current_task.numel() and not 0 <= int(current_task.min()) <= int(current_task.max()) < n_tasks:
        raise ValueError(f"task ids must lie in [0, {n_tasks}), got [{int(current_task.min())}, "
                         f"{int(current_task.max())}]")
    return torch.nn.functional.one_hot(current_task.to(torch.int64), n_tasks).to(torch.float32)


@dataclass
class WindowSpec:
    """Shapes of a training sample (defaults from the paper: window 20, future L in [20, 40])."""

    window: int = 20
    video_frames: int = 64
    future_min: int = 20
    future_max: int = 40
    skill_min: int = 1
    skill_max: int = 10
    frames: str = "state"
    per_video: int = 1  # anchors of one demonstration per group in an epoch's order (1: plain shuffle)

    def __post_init__(self) -> None:
        if self.window <= 0 or self.video_frames <= 0:
            raise ValueError(f"window and video_frames must be positive, got {self.window}, {self.video_frames}")
        if not 0 <= self.future_min <= self.future_max:
            raise ValueError(f"need 0 <= future_min <= future_max, got {self.future_min}, {self.future_max}")
        if not 1 <= self.skill_min <= self.skill_max:
            raise ValueError(f"need 1 <= skill_min <= skill_max, got {self.skill_min}, {self.skill_max}")
        if self.per_video < 1:
            raise ValueError(f"per_video must be >= 1, got {self.per_video}")
        if self.frames not in FRAME_KINDS:
            raise ValueError(f"frames must be one of {list(FRAME_KINDS)}, got {self.frames!r}")


class WindowSampler:
    """Iterate over seeded batches of training windows of a split.

    Args:
        steps: the dataset's memory-mapped steps ``[N]``.
        episodes: the split's episodes ``[E]`` (``start``, ``length``, ``tasks``).
        batch_size: samples per batch.
        spec: sample shapes.
        seed: seed of the anchor order and of the random lengths ``L`` and ``M``.
        drop_last: drop the last incomplete batch of an epoch.
        frames: the video frames of every step ``[N, *frame]``; default the steps' ``observation``
            (``spec.frames="state"``) or ``pixels``; ``spec.frames="task"`` needs them
            (:func:`task_frames`, as :meth:`wldm.data.dataset.DemoSplit.sampler` passes them).

    ``iter(sampler)`` runs one epoch; ``sampler.epoch`` counts them, and each epoch
    reshuffles with a generator seeded by ``(seed, epoch)``, so a run is reproducible
    and can be resumed at an epoch boundary.
    """

    def __init__(
        self,
        steps: TensorDict,
        episodes: TensorDict,
        batch_size: int,
        spec: WindowSpec = WindowSpec(),
        seed: int = 0,
        drop_last: bool = False,
        frames: torch.Tensor | None = None,
    ) -> None:
        if batch_size <= 0:
            raise ValueError(f"batch_size must be positive, got {batch_size}")
        self.steps, self.episodes, self.spec = steps, episodes, spec
        self.batch_size, self.seed, self.drop_last = int(batch_size), int(seed), drop_last
        self.epoch = 0
        if frames is None:
            if spec.frames == "task":
                raise ValueError("frames='task' needs the task frames of every step (task_frames)")
            frames = steps["observation" if spec.frames == "state" else "pixels"]
        elif frames.shape[0] != steps.shape[0]:
            raise ValueError(f"frames must have one row per step ({steps.shape[0]}), got {tuple(frames.shape)}")
        self.frames = frames  # [N, *frame]
        starts = episodes["start"].to(torch.int64)
        lengths = episodes["length"].to(torch.int64)
        # one anchor per step of the split
        self._anchor_episode = torch.repeat_interleave(torch.arange(len(lengths)), lengths)  # [A]
        offsets = torch.cumsum(lengths, 0) - lengths
        self._anchor_t = torch.arange(int(lengths.sum())) - offsets[self._anchor_episode]  # [A]
        self._starts, self._lengths = starts, lengths
        video_idx = torch.zeros(len(lengths), spec.video_frames, dtype=torch.int64)
        video_mask = torch.zeros(len(lengths), spec.video_frames, dtype=torch.bool)
        for e, T in enumerate(lengths.tolist()):
            idx = torch.as_tensor(subsample_indices(T, spec.video_frames))
            video_idx[e, : idx.numel()] = idx
            video_mask[e, : idx.numel()] = True
        self._video_idx, self._video_mask = video_idx, video_mask  # [E, Lv]

    @property
    def n_anchors(self) -> int:
        """Windows per epoch (one per step of the split)."""
        return self._anchor_t.numel()

    def __len__(self) -> int:
        n = self._anchor_t.numel()
        return n // self.batch_size if self.drop_last else -(-n // self.batch_size)

    def __iter__(self) -> Iterator[TensorDict]:
        epoch = self.epoch
        self.epoch += 1
        return self.iter_epoch(epoch)

    def iter_epoch(self, epoch: int, skip: int = 0, shard: tuple[int, int] | None = None) -> Iterator[TensorDict]:
        """The batches of epoch ``epoch`` (a pure function of ``seed`` and ``epoch``), after the first ``skip``.

        ``shard=(rank, world)`` (data parallelism): only this process's rows of each global
        batch, the ``rank``-th of ``world`` contiguous slices (see :func:`shard_rows`); the
        random lengths are drawn for the whole global batch, so every process stays in step.
        """
        g = torch.Generator().manual_seed(int(np.random.SeedSequence([self.seed, epoch]).generate_state(1)[0]))
        order = self._order(g)
        for b in range(len(self)):
            anchors = order[b * self.batch_size : (b + 1) * self.batch_size]
            if b < skip:  # draw the same random lengths, so the generator stays in step
                n = anchors.numel()
                torch.randint(self.spec.future_min, self.spec.future_max + 1, (n,), generator=g)
                torch.randint(self.spec.skill_min, self.spec.skill_max + 1, (n,), generator=g)
                continue
            rows = None if shard is None else shard_rows(anchors.numel(), *shard)
            yield self.gather(self._anchor_episode[anchors], self._anchor_t[anchors], g, rows=rows)

    def _order(self, g: torch.Generator) -> torch.Tensor:
        """The epoch's anchor order ``[A]``: a permutation, grouped by ``spec.per_video``."""
        A, K = self._anchor_t.numel(), self.spec.per_video
        order = torch.randperm(A, generator=g)
        if K == 1:
            return order
        # anchors by episode, in random order within each episode
        by_episode = order[torch.sort(self._anchor_episode[order], stable=True).indices]
        episode = self._anchor_episode[by_episode]
        rank = torch.arange(A) - (torch.cumsum(self._lengths, 0) - self._lengths)[episode]  # [A] rank in its episode
        groups_per_episode = -(-self._lengths // K)
        group = (torch.cumsum(groups_per_episode, 0) - groups_per_episode)[episode] + rank // K  # [A] global group id
        shuffled = torch.randperm(int(groups_per_episode.sum()), generator=g)[group]  # random group order
        return by_episode[torch.sort(shuffled * K + rank % K).indices]

    def sample(self, generator: torch.Generator | None = None) -> TensorDict:
        """One batch of uniformly drawn anchors (with replacement)."""
        g = generator or torch.Generator().manual_seed(self.seed)
        anchors = torch.randint(self._anchor_t.numel(), (self.batch_size,), generator=g)
        return self.gather(self._anchor_episode[anchors], self._anchor_t[anchors], g)

    def gather(self, episode: torch.Tensor, t: torch.Tensor, generator: torch.Generator,
               rows: slice | None = None) -> TensorDict:
        """The sample of anchors ``(episode [B], t [B])``; ``generator`` draws ``L`` and ``M``.

        ``rows``: keep only these rows (the random draws are made for all ``B`` anchors).
        """
        spec, steps = self.spec, self.steps
        B = episode.numel()
        L = torch.randint(spec.future_min, spec.future_max + 1, (B,), generator=generator)
        M = torch.randint(spec.skill_min, spec.skill_max + 1, (B,), generator=generator)
        if rows is not None:
            episode, t, L, M = episode[rows], t[rows], L[rows], M[rows]
            B = episode.numel()
        start, T = self._starts[episode], self._lengths[episode]  # [B]

        # past window o_{t-W+1} .. o_t
        rel = t[:, None] - (spec.window - 1) + torch.arange(spec.window)  # [B, W]
        win_mask = rel >= 0
        win_idx = start[:, None] + rel.clamp(min=0)
        obs = steps["observation"][win_idx] * win_mask[..., None]
        act = steps["action"][win_idx] * win_mask[..., None]
        executed = steps.get("executed_action", None)  # beside clean labels: the actions that were run
        if executed is not None:
            executed = executed[win_idx] * win_mask[..., None]
        clusters = steps["skill", "cluster"][win_idx].masked_fill(~win_mask, IGNORE_INDEX)
        current = steps["current_task"][win_idx].masked_fill(~win_mask, IGNORE_INDEX)

        # whole demonstration video
        v_idx = start[:, None] + self._video_idx[episode]  # [B, Lv]
        v_mask = self._video_mask[episode]
        frames = self.frames
        video = _masked(frames[v_idx], v_mask)

        # future segment f_t .. f_{t+L}
        f_idx, f_mask = _steps_ahead(start, t, T, torch.arange(spec.future_max + 1)[None] <= L[:, None])  # [B, F]
        future = _masked(frames[f_idx], f_mask)
        # skill targets x_t .. x_{t+M-1}
        s_idx, s_mask = _steps_ahead(start, t, T, torch.arange(spec.skill_max)[None] < M[:, None])  # [B, S]
        targets = steps["skill", "cluster"][s_idx].masked_fill(~s_mask, IGNORE_INDEX)

        return TensorDict(
            {
                "observation": obs,
                "action": act,
                **({"executed_action": executed} if executed is not None else {}),
                "mask": win_mask,
                "current_task": current,
                "skill": {"cluster": clusters, "target": targets, "target_mask": s_mask},
                "demo": {"video": video, "mask": v_mask, "tasks": self.episodes["tasks"][episode].clone(),
                         "id": episode.clone()},
                "future": {"video": future, "mask": f_mask, "length": L},
                "meta": {"episode": episode, "t": t},
            },
            batch_size=[B],
        )


def _steps_ahead(start: torch.Tensor, t: torch.Tensor, length: torch.Tensor,
                 keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat indices ``[B, K]`` of steps ``t .. t+K-1`` of episodes starting at ``start`` ``[B]`` with ``length``
    steps (clamped to the last step), and their mask: ``keep`` ``[B, K]`` and inside the episode."""
    rel = t[:, None] + torch.arange(keep.shape[1])  # [B, K]
    return start[:, None] + torch.minimum(rel, length[:, None] - 1), keep & (rel < length[:, None])


def shard_rows(n: int, rank: int, world: int) -> slice:
    """Rows of a batch of ``n`` held by ``rank`` of ``world``: contiguous slices, sizes differing by at most 1."""
    if not 0 <= rank < world:
        raise ValueError(f"rank {rank} is not in [0, {world})")
    if n < world:
        raise ValueError(f"a batch of {n} cannot be split over {world} processes")
    base, extra = divmod(n, world)
    start = rank * base + min(rank, extra)
    return slice(start, start + base + (rank < extra))


def _masked(frames: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Zero the frames ``[B, K, *frame]`` where ``mask`` ``[B, K]`` is False."""
    shape = mask.shape + (1,) * (frames.ndim - mask.ndim)
    return frames * mask.reshape(shape).to(frames.dtype)
