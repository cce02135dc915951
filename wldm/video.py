"""Video helpers shared by the env transforms and the datasets."""

from __future__ import annotations

import numpy as np
import torch


def subsample_indices(length: int, num_frames: int) -> np.ndarray:
    """``num_frames`` indices spread evenly over ``[0, length)``, first and last included.

    With ``length <= num_frames`` every frame is used once (the rest is padding).
    """
    if length <= 0:
        raise ValueError(f"a demonstration needs at least one frame, got {length}")
    if num_frames <= 0:
        raise ValueError(f"num_frames must be positive, got {num_frames}")
    if length <= num_frames:
        return np.arange(length)
    return np.round(np.linspace(0, length - 1, num_frames)).astype(np.int64)


def video_from_frames(frames: torch.Tensor, num_frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Subsample a demonstration ``[T, *frame]`` to ``[num_frames, *frame]`` plus mask ``[num_frames]``.

    Frames are spread evenly along the demonstration; short demonstrations are
    zero-padded at the end with ``mask=False``.
    """
    idx = torch.as_tensor(subsample_indices(frames.shape[0], num_frames))
    video = frames.new_zeros((num_frames, *frames.shape[1:]))
    video[: idx.numel()] = frames[idx]
    mask = torch.zeros(num_frames, dtype=torch.bool)
    mask[: idx.numel()] = True
    return video, mask
