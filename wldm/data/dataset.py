"""Loading a demonstration dataset: the train/test split, whole demonstrations, window sampling."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDict

from wldm.data.kmeans import ActionKMeans
from wldm.data.storage import DatasetIntegrityError, read_meta, verify_manifest
from wldm.data.windows import WindowSampler, WindowSpec, task_frames
from wldm.envs.tasks import get_suite
from wldm.video import video_from_frames

FRAME_KEYS = {"state": "observation", "pixels": "pixels", "task": "current_task"}
DERIVED_FRAMES = ("task",)  # made from what every dataset stores (:func:`wldm.data.windows.task_frames`)


def frame_key(frames: str) -> str:
    """Storage key of the video frames of kind ``frames`` (``"state"``, ``"pixels"``; ``"task"``: the step's
    task id, of which the frame is the one-hot)."""
    try:
        return FRAME_KEYS[frames]
    except KeyError:
        raise ValueError(f"frames must be one of {sorted(FRAME_KEYS)}, got {frames!r}") from None


@dataclass
class DemoSplit:
    """The demonstrations of one side of the split (``train`` or ``test``).

    Attributes:
        name: ``"train"`` or ``"test"``.
        combos: the combinations of this split.
        steps: the dataset's memory-mapped steps ``[N]`` (shared by both splits).
        episodes: the episodes of this split ``[E]`` (``start``, ``length``, ``tasks``, ...).
        kmeans: the dataset's action clustering.
    """

    name: str
    combos: list[str]
    steps: TensorDict
    episodes: TensorDict
    kmeans: ActionKMeans
    available_frames: tuple[str, ...]
    suite_name: str
    _task_frames: torch.Tensor | None = field(default=None, init=False, repr=False)  # [N, n_tasks], made once

    def __len__(self) -> int:
        """Number of demonstrations."""
        return self.episodes.shape[0]

    @property
    def n_steps(self) -> int:
        return int(self.episodes["length"].sum())

    def observation_statistics(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, std)`` ``[obs_dim]`` float32 of the split's observations (every step of every demonstration)."""
        index = torch.cat([torch.arange(s, s + n) for s, n in zip(self.episodes["start"].tolist(),
                                                                  self.episodes["length"].tolist())])
        obs = self.steps["observation"][index].float()  # [n_steps, obs_dim]
        return obs.mean(0), obs.std(0)

    def episode(self, i: int) -> TensorDict:
        """The whole ``i``-th demonstration of the split, ``[T]`` (read from disk)."""
        start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
        return self.steps[start : start + length].clone()

    def frame_steps(self, frames: str = "state") -> torch.Tensor:
        """The video frames of kind ``frames`` of every step of the dataset ``[N, *frame]`` (both splits:
        the steps are shared); ``"task"`` frames are made once and kept."""
        key = self._check_frames(frames)
        if frames not in DERIVED_FRAMES:
            return self.steps[key]
        if self._task_frames is None:
            self._task_frames = task_frames(self.steps[key], get_suite(self.suite_name).n_tasks)
        return self._task_frames

    def demo_videos(self, frames: str = "state", combo: str | None = None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(frames [T, *frame], tasks [N])]`` of the split (or of one combination), for
        :class:`wldm.envs.transforms.DemoVideo` at evaluation."""
        source = self.frame_steps(frames)
        suite = get_suite(self.suite_name)
        out = []
        for i in range(len(self)):
            tasks = self.episodes["tasks"][i]
            if combo is not None and suite.format(tasks.tolist()) != combo:
                continue
            start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
            out.append((source[start : start + length].clone(), tasks.clone()))
        return out

    def video(self, i: int, num_frames: int, frames: str = "state") -> tuple[torch.Tensor, torch.Tensor]:
        """The ``i``-th demonstration subsampled to ``num_frames`` frames, and its mask."""
        source = self.frame_steps(frames)
        start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
        return video_from_frames(source[start : start + length], num_frames)

    def sampler(self, batch_size: int, spec: WindowSpec | None = None, seed: int = 0, **kwargs) -> WindowSampler:
        """Seeded window sampler over this split's steps (see :class:`WindowSampler`).

        Keyword arguments override fields of ``spec`` (e.g. ``window=20, frames="pixels"``).
        """
        if len(self) == 0:
            raise ValueError(f"the {self.name} split has no demonstrations")
        spec = WindowSpec(**({**(spec.__dict__ if spec else {}), **kwargs}))
        return WindowSampler(self.steps, self.episodes, batch_size=batch_size, spec=spec, seed=seed,
                             frames=self.frame_steps(spec.frames))

    def _check_frames(self, frames: str) -> str:
        key = frame_key(frames)
        if frames not in self.available_frames and frames not in DERIVED_FRAMES:
            raise ValueError(
                f"this dataset has {list(self.available_frames)} frames, not {frames!r}; "
                "collect with --pixels for pixel videos"
            )
        return key


@dataclass
class DemoDataset:
    """A demonstration dataset on disk: meta data, both splits, and the action k-means."""

    path: Path
    meta: dict
    steps: TensorDict
    episodes: TensorDict
    kmeans: ActionKMeans
    train: DemoSplit
    test: DemoSplit

    @property
    def suite(self) -> str:
        return self.meta["suite"]

    @property
    def hash(self) -> str:
        """Content hash of the files, or of files and split for a re-split dataset (what checkpoints record)."""
        return self.meta["hash"]

    @property
    def split_name(self) -> str | None:
        """The suite's named split this dataset was re-split to (:func:`resplit`), or ``None``: as collected."""
        return self.meta.get("split_name")

    @property
    def obs_dim(self) -> int:
        return self.steps["observation"].shape[-1]

    @property
    def act_dim(self) -> int:
        return self.steps["action"].shape[-1]

    def summary(self) -> str:
        """What ``wldm data info`` prints."""
        m = self.meta
        lines = [
            f"dataset   {self.path}",
            f"suite     {m['suite']}   frames: {', '.join(m['frames'])}   wldm {m['wldm_version']}",
            f"hash      {m['hash']}" + (f"   (split {m['split_name']} of {m['base_hash'][:12]})"
                                           if "split_name" in m else ""),
            f"episodes  {m['n_episodes']}   steps {m['n_steps']}   "
            f"(mean {m['n_steps'] / max(m['n_episodes'], 1):.0f} per demo)",
            f"k-means   {self.kmeans.n_clusters} action clusters (fitted on train actions)",
            f"on disk   {sum(e['size'] for e in m['manifest'].values()) / 2**20:.1f} MiB in {len(m['manifest'])} files",
            f"collected seed {m['seed']}; kept {m['collection']['kept']}, rejected {m['collection']['rejected']}",
            "",
            "| combination | split | demos | steps |",
            "|---|---|---|---|",
        ]
        combo_of = self.episodes["combo"]
        for i, c in enumerate(m["combos"]):
            sel = combo_of == i
            split = "test" if c in m["split"]["test"] else "train"
            lines.append(f"| {c} | {split} | {int(sel.sum())} | {int(self.episodes['length'][sel].sum())} |")
        lines.append(
            f"\ntrain: {len(m['split']['train'])} combinations, {len(self.train)} demos, {self.train.n_steps} steps"
        )
        lines.append(f"test:  {len(m['split']['test'])} combinations, {len(self.test)} demos, {self.test.n_steps} steps")
        return "\n".join(lines)


def load_dataset(path: str | Path, verify: bool | str = True, split: str | None = None) -> DemoDataset:
    """Open a dataset written by ``wldm collect`` (lazily: steps stay memory-mapped).

    Args:
        path: the dataset directory.
        verify: ``True`` checks every file's size and SHA-256 against the manifest,
            ``"size"`` only sizes, ``False`` nothing.
        split: ``None``: the split it was collected with (the paper's held-out
            combinations); or one of the suite's named alternatives (``Suite.splits``,
            e.g. ``"train15"``: 9 held out, the paper's Table 3), see :func:`resplit`.

    Raises:
        DatasetIntegrityError: the dataset is incomplete, truncated or was modified.
        ValueError: an unknown ``split``, or one whose held-out combinations the dataset lacks.
    """
    path = Path(path)
    meta = read_meta(path)
    if verify:
        verify_manifest(path, meta["manifest"], check_hashes=verify != "size")
    try:
        steps = TensorDict.load_memmap(path / "steps", allow_pickle=False)
        episodes = TensorDict.load_memmap(path / "episodes", allow_pickle=False)
        centers = TensorDict.load_memmap(path / "kmeans", allow_pickle=False)["centers"]
    except Exception as e:  # a broken memmap layout that no manifest check saw
        raise DatasetIntegrityError(f"{path}: could not open the memory-mapped data: {e}") from e
    if steps.shape[0] != meta["n_steps"] or episodes.shape[0] != meta["n_episodes"]:
        raise DatasetIntegrityError(
            f"{path}: {steps.shape[0]} steps / {episodes.shape[0]} episodes on disk, "
            f"meta says {meta['n_steps']} / {meta['n_episodes']}"
        )
    kmeans = ActionKMeans(torch.as_tensor(centers))
    suite = get_suite(meta["suite"])
    train_set, test_set = set(meta["split"]["train"]), set(meta["split"]["test"])
    if train_set & test_set:
        raise DatasetIntegrityError(f"{path}: train and test share combinations {sorted(train_set & test_set)}")
    if not test_set <= set(suite.test_combos) or train_set & set(suite.test_combos):
        raise DatasetIntegrityError(f"{path}: its split disagrees with the suite's held-out combinations")
    if split is not None:
        meta, steps, episodes, kmeans = resplit(path, meta, steps, episodes, split)
    is_test = episodes["is_test"].clone()
    frames = tuple(meta["frames"])

    def side(name: str, mask: torch.Tensor) -> DemoSplit:
        return DemoSplit(name, meta["split"][name], steps, episodes[mask].clone(), kmeans, frames, meta["suite"])

    return DemoDataset(path, meta, steps, episodes, kmeans, side("train", ~is_test), side("test", is_test))


_SPLIT_KMEANS: dict[tuple[str, str], torch.Tensor] = {}  # (dataset hash, split) -> refitted centres, per process


def resplit(path: Path, meta: dict, steps: TensorDict, episodes: TensorDict, split: str):
    """The dataset's ``(meta, steps, episodes, kmeans)`` with the suite's named held-out set ``split``.

    The held-out combinations become the test split and every other combination of the
    dataset the training one. The action k-means is refitted on the new training actions
    (as ``wldm collect`` fits it: the skill labels are training data) and the steps'
    ``("skill", "cluster")`` relabelled, in memory: nothing on disk changes. The new
    ``meta["hash"]`` names data and split together (``meta["base_hash"]``: the files'), so
    a checkpoint records which split it trained on.
    """
    import hashlib

    suite = get_suite(meta["suite"])
    test = suite.split_test_combos(split)
    combos = list(meta["combos"])
    missing = [c for c in test if c not in combos]
    if missing:
        raise ValueError(f"{path}: split {split!r} holds out {list(test)}, but the dataset has no demonstrations "
                         f"of {missing}; expected a dataset of every combination (`wldm collect` defaults)")
    train = [c for c in combos if c not in test]
    episodes = episodes.clone()  # [E], in memory
    episodes["is_test"] = torch.tensor([combos[i] in test for i in episodes["combo"].tolist()], dtype=torch.bool)
    key = (meta["hash"], split)
    if key not in _SPLIT_KMEANS:
        train_steps = ~episodes["is_test"][steps["episode"]]  # [N]
        fitted = ActionKMeans.fit(steps["action"][train_steps], n_clusters=int(meta["config"]["n_clusters"]),
                                  seed=int(meta["seed"]))
        _SPLIT_KMEANS[key] = fitted.centers
    kmeans = ActionKMeans(_SPLIT_KMEANS[key])
    steps = steps.clone(False)  # the same memory-mapped leaves, but for the relabelled clusters
    steps.set(("skill", "cluster"), torch.cat([kmeans.assign(steps["action"][s : s + 65536])
                                              for s in range(0, steps.shape[0], 65536)]))
    meta = meta | {
        "split": {"train": train, "test": [c for c in combos if c in test]},
        "split_name": split,
        "base_hash": meta["hash"],
        "hash": hashlib.sha256(f"{meta['hash']}:split={split}".encode()).hexdigest(),
    }
    return meta, steps, episodes, kmeans
