"""Loading a demonstration dataset: the train/test split, whole demonstrations, window sampling."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict

from wldm.data.kmeans import ActionKMeans
from wldm.data.storage import DatasetIntegrityError, read_meta, verify_manifest
from wldm.data.windows import WindowSampler, WindowSpec
from wldm.envs.tasks import get_suite
from wldm.video import video_from_frames

FRAME_KEYS = {"state": "observation", "pixels": "pixels"}


def frame_key(frames: str) -> str:
    """Storage key of the video frames of kind ``frames`` (``"state"`` or ``"pixels"``)."""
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

    def __len__(self) -> int:
        """Number of demonstrations."""
        return self.episodes.shape[0]

    @property
    def n_steps(self) -> int:
        return int(self.episodes["length"].sum())

    def episode(self, i: int) -> TensorDict:
        """The whole ``i``-th demonstration of the split, ``[T]`` (read from disk)."""
        start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
        return self.steps[start : start + length].clone()

    def demo_videos(self, frames: str = "state", combo: str | None = None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(frames [T, *frame], tasks [N])]`` of the split (or of one combination), for
        :class:`wldm.envs.transforms.DemoVideo` at evaluation."""
        key = self._check_frames(frames)
        suite = get_suite(self.suite_name)
        out = []
        for i in range(len(self)):
            tasks = self.episodes["tasks"][i]
            if combo is not None and suite.format(tasks.tolist()) != combo:
                continue
            start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
            out.append((self.steps[key][start : start + length].clone(), tasks.clone()))
        return out

    def video(self, i: int, num_frames: int, frames: str = "state") -> tuple[torch.Tensor, torch.Tensor]:
        """The ``i``-th demonstration subsampled to ``num_frames`` frames, and its mask."""
        key = self._check_frames(frames)
        start, length = int(self.episodes["start"][i]), int(self.episodes["length"][i])
        return video_from_frames(self.steps[key][start : start + length], num_frames)

    def sampler(self, batch_size: int, spec: WindowSpec | None = None, seed: int = 0, **kwargs) -> WindowSampler:
        """Seeded window sampler over this split's steps (see :class:`WindowSampler`).

        Keyword arguments override fields of ``spec`` (e.g. ``window=20, frames="pixels"``).
        """
        if len(self) == 0:
            raise ValueError(f"the {self.name} split has no demonstrations")
        spec = WindowSpec(**({**(spec.__dict__ if spec else {}), **kwargs}))
        self._check_frames(spec.frames)
        return WindowSampler(self.steps, self.episodes, batch_size=batch_size, spec=spec, seed=seed)

    def _check_frames(self, frames: str) -> str:
        key = frame_key(frames)
        if frames not in self.available_frames:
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
        return self.meta["hash"]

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
            f"hash      {m['hash']}",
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


def load_dataset(path: str | Path, verify: bool | str = True) -> DemoDataset:
    """Open a dataset written by ``wldm collect`` (lazily: steps stay memory-mapped).

    Args:
        path: the dataset directory.
        verify: ``True`` checks every file's size and SHA-256 against the manifest,
            ``"size"`` only sizes, ``False`` nothing.

    Raises:
        DatasetIntegrityError: the dataset is incomplete, truncated or was modified.
    """
    path = Path(path)
    meta = read_meta(path)
    if verify:
        verify_manifest(path, meta["manifest"], check_hashes=verify != "size")
    try:
        steps = TensorDict.load_memmap(path / "steps")
        episodes = TensorDict.load_memmap(path / "episodes")
        centers = TensorDict.load_memmap(path / "kmeans")["centers"]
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
    is_test = episodes["is_test"].clone()
    frames = tuple(meta["frames"])

    def split(name: str, mask: torch.Tensor) -> DemoSplit:
        return DemoSplit(name, meta["split"][name], steps, episodes[mask].clone(), kmeans, frames, meta["suite"])

    return DemoDataset(path, meta, steps, episodes, kmeans, split("train", ~is_test), split("test", is_test))
