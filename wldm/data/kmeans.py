"""Action k-means: the bins of the BeT action head and the skill labels of WL-DM."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class ActionKMeans(nn.Module):
    """K-means centres over actions, with nearest-centre assignment and offsets.

    Fitted with scikit-learn's ``KMeans`` (k-means++ init, several restarts); assigning
    is a torch ``cdist`` so it runs on any device inside a model or loss.

    Args:
        centers: ``[K, act_dim]`` cluster centres.
    """

    def __init__(self, centers: torch.Tensor) -> None:
        super().__init__()
        if centers.ndim != 2:
            raise ValueError(f"centers must be [K, act_dim], got shape {tuple(centers.shape)}")
        self.register_buffer("centers", centers.to(torch.float32).clone())

    @property
    def n_clusters(self) -> int:
        return self.centers.shape[0]

    @classmethod
    def fit(cls, actions: torch.Tensor, n_clusters: int = 32, seed: int = 0, n_init: int = 4) -> "ActionKMeans":
        """Fit on ``actions`` ``[N, act_dim]``."""
        from sklearn.cluster import KMeans

        x = torch.as_tensor(actions, dtype=torch.float32).reshape(-1, actions.shape[-1]).numpy()
        if x.shape[0] < n_clusters:
            raise ValueError(f"k-means with {n_clusters} clusters needs at least as many actions, got {x.shape[0]}")
        km = KMeans(n_clusters=n_clusters, n_init=n_init, random_state=seed).fit(x.astype(np.float64))
        return cls(torch.as_tensor(km.cluster_centers_, dtype=torch.float32))

    def assign(self, actions: torch.Tensor) -> torch.Tensor:
        """Nearest-centre ids ``[*B]`` (long) of ``actions`` ``[*B, act_dim]``."""
        flat = actions.reshape(-1, actions.shape[-1]).to(self.centers)
        ids = torch.cdist(flat, self.centers).argmin(-1)
        return ids.reshape(actions.shape[:-1])

    def offsets(self, actions: torch.Tensor, ids: torch.Tensor | None = None) -> torch.Tensor:
        """``actions - centers[ids]`` ``[*B, act_dim]`` (ids default to the nearest centres)."""
        ids = self.assign(actions) if ids is None else ids
        return actions.to(self.centers) - self.centers[ids]

    def forward(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ids = self.assign(actions)
        return ids, self.offsets(actions, ids)
