"""A collection's per-combination shards merged into the dataset: one memory-mapped step table, its
episodes, the k-means action bins of its training split, and ``meta.json`` with the manifest and hash."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from tensordict import TensorDict

import wldm
from wldm.data.kmeans import ActionKMeans
from wldm.data.storage import FORMAT_VERSION, atomic_directory, content_hash, file_manifest, write_meta
from wldm.envs.tasks import get_suite

if TYPE_CHECKING:
    from wldm.data.collect import CollectConfig


def _merge_steps(parts: list[TensorDict], metas: list[list[dict]], starts: np.ndarray, n_steps: int,
                 prefix: Path) -> TensorDict:
    """The shards' steps in one memory-mapped ``[n_steps]`` TensorDict at ``prefix``, each step with its
    ``"episode"`` and ``"step"`` index (and a ``("skill", "cluster")`` to fill)."""
    template = parts[0][0].clone()
    template["episode"] = torch.zeros((), dtype=torch.int64)
    template["step"] = torch.zeros((), dtype=torch.int64)
    template["skill", "cluster"] = torch.zeros((), dtype=torch.int64)
    steps = template.expand(n_steps).memmap_like(prefix=prefix)
    ep = 0
    for part, ms in zip(parts, metas):
        local = 0
        for m in ms:
            s, T = int(starts[ep]), m["length"]
            chunk = part[local : local + T]
            local += T
            for key in chunk.keys(True, True):
                steps[key][s : s + T] = chunk[key]
            steps["episode"][s : s + T] = ep
            steps["step"][s : s + T] = torch.arange(T)
            ep += 1
    return steps


def _dataset_meta(cfg: "CollectConfig", combos: list[str], metas: list[list[dict]], test: set, stats: dict,
                  manifest: dict) -> dict:
    """``meta.json`` of a collected dataset: what it holds, its split, how it was collected, its hash."""
    lengths = [m["length"] for ms in metas for m in ms]
    per_combo = {c: len(ms) for c, ms in zip(combos, metas)}
    meta = {
        "format_version": FORMAT_VERSION,
        "wldm_version": wldm.__version__,
        "suite": cfg.suite,
        "combos": combos,
        "demos_per_combo": per_combo,
        "split": {
            "train": [c for c in combos if c not in test],
            "test": [c for c in combos if c in test],
        },
        "n_episodes": len(lengths),
        "n_steps": sum(lengths),
        "frames": ["state"] + (["pixels"] if cfg.pixels else []),
        "config": asdict(cfg) | {"combos": combos},
        "expert": asdict(cfg.expert_config()),
        "seed": cfg.seed,
        "collection": stats,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "manifest": manifest,
        "hash": content_hash(manifest),
    }
    return meta


def consolidate(cfg: "CollectConfig", combos: list[str], shards: Path, out: Path, overwrite: bool, stats: dict) -> None:
    """Merge the per-combination shards into one memory-mapped dataset, fit k-means, write meta."""
    suite = get_suite(cfg.suite)
    parts = [TensorDict.load_memmap(shards / c, allow_pickle=False) for c in combos]
    metas = [json.loads((shards / c / "episodes.json").read_text())["episodes"] for c in combos]
    lengths = [m["length"] for ms in metas for m in ms]
    n_steps, n_eps = sum(lengths), len(lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    test = set(suite.test_combos)

    with atomic_directory(out, overwrite=overwrite) as tmp:
        steps = _merge_steps(parts, metas, starts, n_steps, tmp / "steps")
        combo_index = torch.tensor([combos.index(m["combo"]) for ms in metas for m in ms])
        episodes = TensorDict(
            {
                "start": torch.as_tensor(starts, dtype=torch.int64),
                "length": torch.as_tensor(lengths, dtype=torch.int64),
                "tasks": torch.tensor([list(suite.parse(m["combo"])) for ms in metas for m in ms]),
                "seed": torch.tensor([m["seed"] for ms in metas for m in ms], dtype=torch.int64),
                "combo": combo_index,
                "is_test": torch.tensor([m["combo"] in test for ms in metas for m in ms]),
            },
            batch_size=[n_eps],
        )
        episodes.memmap(prefix=tmp / "episodes")

        train_mask = ~episodes["is_test"][steps["episode"]]
        train_actions = steps["action"][train_mask]
        if train_actions.shape[0] == 0:
            train_actions = steps["action"]  # a collection of test orders only
        kmeans = ActionKMeans.fit(train_actions, n_clusters=cfg.n_clusters, seed=cfg.seed)
        TensorDict({"centers": kmeans.centers}, batch_size=[]).memmap(prefix=tmp / "kmeans")
        for s in range(0, n_steps, 65536):
            steps["skill", "cluster"][s : s + 65536] = kmeans.assign(steps["action"][s : s + 65536])

        manifest = file_manifest(tmp)
        meta = _dataset_meta(cfg, combos, metas, test, stats, manifest)
        write_meta(tmp, meta)
