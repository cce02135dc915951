"""Demonstration datasets: collection, on-disk storage, the split, window sampling, action k-means."""

from wldm.data.dataset import DemoDataset, DemoSplit, load_dataset
from wldm.data.kmeans import ActionKMeans
from wldm.data.storage import DatasetIntegrityError
from wldm.data.windows import IGNORE_INDEX, WindowSampler, WindowSpec

__all__ = [
    "IGNORE_INDEX",
    "ActionKMeans",
    "DatasetIntegrityError",
    "DemoDataset",
    "DemoSplit",
    "WindowSampler",
    "WindowSpec",
    "load_dataset",
]
