"""Collect expert demonstrations of every task combination into an on-disk dataset.

``wldm collect --suite metaworld --out data/mw`` runs the scripted expert through a
TorchRL ``Collector`` over parallel workers (a ``ParallelEnv``; each worker runs a
fixed plan of ``(combination, episode seed)`` episodes), keeps the demonstrations
that completed every task in order, and writes the dataset atomically.

Resuming: demonstrations are first written per combination into a hidden
``.<name>.partial`` directory next to the output; a rerun with the same settings
reuses the finished combinations, a rerun with other settings starts over.  The
dataset itself appears (by a rename) only once it is complete.

Which demonstrations are kept: a combination keeps its first ``demos_per_combo`` successes to
*finish*, and its replacements for rejected episodes run in a later pass, split with the rest of
that pass's plan over the workers, which step in lockstep, ``frames_per_batch`` frames at a time.
When a combination's replacements fall to two workers, the one that finishes first is kept. So the
data is a deterministic function of the settings *and* of ``workers`` and ``frames_per_batch``
(the same on every CPU tried), and both are part of the collection's identity: recorded in its
``meta.json`` and in the fingerprint a resumed collection must match. ``wldm collect --seed 4``
gives other data with 2 workers than with 1 (docs/data.md, "Reproducing the data").
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from wldm.atomic import write_json_atomic
from wldm.collectors import shutdown_collector
from wldm.data.consolidate import consolidate
from wldm.data.storage import META_FILE
from wldm.envs.registry import DEFAULT_SUITE, suite_definition
from wldm.envs.tasks import get_suite
from wldm.rundir import locked

STEP_KEYS = ("observation", "action", "current_task", ("next", "task_completed"), ("next", "success_count"))


SUITE_DEFAULT_FIELDS = ("demos_per_combo", "camera", "max_episode_steps", "max_passes")  # None: the suite's own


@dataclass
class CollectConfig:
    """What to collect.  Defaults follow the paper: 20 demonstrations of each of the 24 orders."""

    suite: str = DEFAULT_SUITE  # a registered suite (wldm.envs.register_suite)
    combos: list[str] | None = None  # default: the suite's dataset combinations
    demos_per_combo: int | None = None  # default: the suite's (20 Meta-World, 24 Kitchen: ~566 over 24 combinations)
    pixels: bool = False
    image_size: int = 64
    camera: str | None = None  # default: the suite's ("wldm_front" Meta-World, the env's view Kitchen)
    seed: int = 0
    workers: int = 2  # changes which replacements are kept (the module's docstring): the published data uses 2
    max_episode_steps: int | None = None  # default: the suite's budget (1000 Meta-World, 500 Kitchen)
    n_clusters: int = 32
    max_passes: int | None = None  # rounds of replacement episodes for rejected demonstrations (the suite's: 4; Kitchen 10)
    frames_per_batch: int = 200  # per worker; changes which replacements are kept, like ``workers``
    expert: dict = field(default_factory=dict)  # settings of the suite's expert to change, e.g. {"dart_std": 0.1}

    def expert_config(self):
        """The expert's full settings (the suite's defaults with :attr:`expert` applied)."""
        from wldm.envs import expert_config

        return expert_config(self.suite, self.expert)

    def resolved_combos(self) -> list[str]:
        suite = get_suite(self.suite)
        combos = list(self.combos) if self.combos else list(suite.dataset_combos())
        for c in combos:
            suite.parse(c)
        if len(set(combos)) != len(combos):
            raise ValueError(f"combinations repeat: {combos}")
        return combos

    def __post_init__(self) -> None:
        definition = suite_definition(self.suite)
        for name in SUITE_DEFAULT_FIELDS:
            if getattr(self, name) is None:
                setattr(self, name, getattr(definition, name))

    def validate(self) -> None:
        for name in ("demos_per_combo", "image_size", "workers", "max_episode_steps", "n_clusters", "frames_per_batch"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        self.resolved_combos()
        self.expert_config()

    def fingerprint(self) -> str:
        """What the demonstrations depend on, ``workers`` and ``frames_per_batch`` included (which of a
        combination's replacements is kept depends on them: the module's docstring)."""
        keys = ("suite", "pixels", "image_size", "camera", "seed", "max_episode_steps", "workers", "frames_per_batch")
        record = {k: getattr(self, k) for k in keys}
        if self.expert:
            record["expert"] = asdict(self.expert_config())
        return hashlib.sha256(json.dumps(record).encode()).hexdigest()[:16]


def episode_seed(seed: int, combo_index: int, attempt: int, k: int) -> int:
    """The deterministic seed of the ``k``-th planned episode of a combination in a pass."""
    return int(np.random.SeedSequence([seed, combo_index, attempt, k]).generate_state(1)[0] & 0x7FFFFFFF)


def _split_plan(plan: list, workers: int) -> list[list]:
    """Contiguous chunks (combination-major), so each worker finishes combinations one by one."""
    n = min(workers, len(plan))
    bounds = np.linspace(0, len(plan), n + 1).round().astype(int)
    return [plan[bounds[i] : bounds[i + 1]] for i in range(n)]


def _expert_collector(chunks: list[list], cfg: CollectConfig):
    """``(collector, its env or None, the step keys to keep)``: the suite's expert over one env per chunk of
    the plan, in this process (one chunk) or in a ``MultiSyncCollector``'s worker processes."""
    from torchrl.collectors import Collector, MultiSyncCollector

    from wldm.envs import expert_policy, make_env

    makers = [
        partial(
            make_env,
            suite=suite_definition(cfg.suite),  # (a worker imports a user's suite module by unpickling it)
            tasks=chunk[0][0],
            pixels=cfg.pixels,
            image_size=cfg.image_size,
            camera=cfg.camera,
            max_episode_steps=cfg.max_episode_steps,
            episode_plan=[(c, s) for c, s, _ in chunk],
        )
        for chunk in chunks
    ]
    policy = expert_policy(cfg.suite, seed=cfg.seed, config=cfg.expert)
    labels = ["expert_action"] if "expert_action" in policy.out_keys else []
    keys = list(STEP_KEYS) + labels + (["pixels"] if cfg.pixels else []) + ["task_order", "episode_seed"]
    if len(makers) > 1:
        env = None
        collector = MultiSyncCollector(
            makers, policy, frames_per_batch=cfg.frames_per_batch * len(makers), total_frames=-1, cat_results="stack"
        )
    else:
        env = makers[0]()
        collector = Collector(env, policy, frames_per_batch=cfg.frames_per_batch, total_frames=-1)
    return collector, env, keys


def run_plan(plan: list[tuple[str, int, int]], cfg: CollectConfig) -> Iterator[tuple[int, TensorDict]]:
    """Run planned ``(combo, episode_seed, plan_index)`` episodes; yield ``(plan_index, steps [T])``.

    With several workers each runs its own env and expert in a process of a
    ``MultiSyncCollector`` (the main process only receives batches, and blocks
    while waiting instead of spinning, which matters on a 2-core machine).
    """
    chunks = _split_plan(plan, cfg.workers)
    collector, env, keys = _expert_collector(chunks, cfg)
    pending: list[list[TensorDict]] = [[] for _ in chunks]
    finished = [0] * len(chunks)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the main process only moves small tensors; spare the cores for the workers
    try:
        for batch in collector:
            batch = batch.reshape(len(chunks), -1)  # [workers, time]
            done = batch["next", "done"].reshape(len(chunks), -1)
            for w in range(len(chunks)):
                start = 0
                for t in done[w].nonzero().flatten().tolist():
                    pieces = pending[w] + [batch[w, start : t + 1].select(*keys)]
                    pending[w] = []
                    start = t + 1
                    if finished[w] < len(chunks[w]):
                        yield chunks[w][finished[w]][2], as_demonstration(torch.cat(pieces))
                    finished[w] += 1
                if start < batch.shape[1]:
                    pending[w].append(batch[w, start:].select(*keys))
            if all(f >= len(c) for f, c in zip(finished, chunks)):
                break
    finally:
        torch.set_num_threads(threads)
        shutdown_collector(collector)
        if env is not None and not env.is_closed:
            env.close()


def as_demonstration(steps: TensorDict) -> TensorDict:
    """The steps as stored: where the expert labels its steps apart from what it executed
    (``"expert_action"``), the label becomes ``"action"`` and the executed action ``"executed_action"``."""
    if "expert_action" not in steps.keys():
        return steps
    steps = steps.clone(recurse=False)
    steps["executed_action"] = steps["action"]
    steps["action"] = steps.pop("expert_action")
    return steps


def _partial_dir(out: Path) -> Path:
    return out.parent / f".{out.name}.partial"


def _write_shard(shards: Path, combo: str, episodes: list[TensorDict], metas: list[dict]) -> None:
    steps = torch.cat(episodes)
    tmp = shards / f".{combo}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    steps.memmap(prefix=tmp)
    write_json_atomic(tmp / "episodes.json", {"episodes": metas})
    os.replace(tmp, shards / combo)


def check_output_dataset(out: Path, overwrite: bool) -> bool:
    """Whether collecting into ``out`` replaces what is there (``False``: nothing is there).

    Only what wldm wrote is ever replaced: a wldm dataset (its ``meta.json`` and the files of its
    manifest), with ``overwrite``, or an empty folder. Anything else is refused, before any work."""
    if not out.exists():
        return False
    if not out.is_dir():
        raise FileExistsError(f"{out} is a file, not a dataset folder; choose another output path")
    if not any(out.iterdir()):
        return True
    contents = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() or p.is_symlink())
    if not (out / META_FILE).is_file():
        raise FileExistsError(f"{out} is not a wldm dataset (no {META_FILE}) and is not empty ({contents[:3]}"
                              f"{' ...' if len(contents) > 3 else ''}); refusing to replace it, with or without "
                              f"--overwrite: choose another output path")
    if not overwrite:
        raise FileExistsError(f"{out} already holds a dataset; pass --overwrite (overwrite=True) to replace it")
    try:
        manifest = json.loads((out / META_FILE).read_text())["manifest"]
    except (ValueError, KeyError, TypeError):
        raise FileExistsError(f"{out}/{META_FILE} is no wldm dataset's (unreadable or without its manifest); "
                              f"refusing to replace the folder: remove it yourself") from None
    foreign = [c for c in contents if c != META_FILE and c not in manifest]
    if foreign:
        raise FileExistsError(f"{out} holds files that are not its dataset's ({foreign[:3]}"
                              f"{' ...' if len(foreign) > 3 else ''}); refusing to replace it: move them first")
    return True


def collect(cfg: CollectConfig, out: str | Path, overwrite: bool = False, progress: bool = True) -> Path:
    """Collect the demonstrations of ``cfg`` and write the dataset to ``out``.  Returns ``out``.

    ``out`` must be new, an empty folder, or (with ``overwrite``) a wldm dataset and nothing else
    (:func:`check_output_dataset`); that is checked before any work. While it collects, the process holds
    a lock beside ``out`` (``.<name>.lock``): a second collection into ``out`` is refused with its PID."""
    cfg.validate()
    out = Path(out)
    check_output_dataset(out, overwrite)
    with locked(out, lock_file=out.parent / f".{out.name}.lock"):
        replace = check_output_dataset(out, overwrite)  # again, under the lock
        return _collect(cfg, out, replace, progress)


def _prepare_shards(cfg: CollectConfig, partial_dir: Path) -> Path:
    """The shard folder of a collection into ``partial_dir``: the combinations a killed collection of the same
    settings finished are kept, anything else (other settings, half-written shards) removed."""
    shards = partial_dir / "shards"
    fingerprint_file = partial_dir / "config.json"
    if partial_dir.exists():
        previous = json.loads(fingerprint_file.read_text()) if fingerprint_file.exists() else {}
        if previous.get("fingerprint") != cfg.fingerprint() or previous.get("demos_per_combo") != cfg.demos_per_combo:
            shutil.rmtree(partial_dir)  # other settings: restart cleanly
    shards.mkdir(parents=True, exist_ok=True)
    write_json_atomic(fingerprint_file, {"fingerprint": cfg.fingerprint(), "demos_per_combo": cfg.demos_per_combo})
    for stale in shards.glob(".*.tmp"):
        shutil.rmtree(stale, ignore_errors=True)
    return shards


def _plan_pass(cfg: CollectConfig, combos: list[str], kept: dict, attempt: int) -> tuple[list, dict]:
    """Pass ``attempt``'s episodes of the unfinished ``combos``: what each still needs (one spare after the
    first pass), as ``(combo, episode seed, plan index)``, and per plan index ``(combo, seed, order key)``."""
    all_combos = get_suite(cfg.suite).all_combos()
    plan, plan_meta = [], {}
    for c in combos:
        need = cfg.demos_per_combo - len(kept[c])
        for k in range(need if attempt == 0 else need + 1):
            s = episode_seed(cfg.seed, all_combos.index(c), attempt, k)
            plan_meta[len(plan)] = (c, s, (attempt, k))
            plan.append((c, s, len(plan)))
    return plan, plan_meta


def _collect(cfg: CollectConfig, out: Path, replace: bool, progress: bool) -> Path:
    combos = cfg.resolved_combos()
    suite = get_suite(cfg.suite)
    partial_dir = _partial_dir(out)
    shards = _prepare_shards(cfg, partial_dir)

    done = {c for c in combos if (shards / c / "episodes.json").exists()}
    kept: dict[str, list[tuple[tuple[int, int], TensorDict, dict]]] = {c: [] for c in combos if c not in done}
    rejected = 0
    t0 = time.perf_counter()
    bar = tqdm(total=len(combos) * cfg.demos_per_combo, desc="demos", disable=not progress, unit="demo")
    bar.update(len(done) * cfg.demos_per_combo)
    for attempt in range(cfg.max_passes):
        plan, plan_meta = _plan_pass(cfg, [c for c in combos if c not in done], kept, attempt)
        if not plan:
            break
        for index, steps in run_plan(plan, cfg):
            combo, seed, order_key = plan_meta[index]
            if combo in done:
                continue
            # all tasks done in the demanded order (the env then terminates the episode)
            if int(steps[-1]["next", "success_count"]) != suite.combo_length:
                rejected += 1
                bar.set_postfix(kept=bar.n, rejected=rejected)
                continue
            meta = {"combo": combo, "seed": seed, "length": int(steps.shape[0])}
            kept[combo].append((order_key, steps.exclude("task_order", "episode_seed"), meta))
            bar.update(1)
            bar.set_postfix(kept=bar.n, rejected=rejected)
            if len(kept[combo]) == cfg.demos_per_combo:  # the first to finish: the module's docstring
                kept[combo].sort(key=lambda e: e[0])
                _write_shard(shards, combo, [e[1] for e in kept[combo]], [e[2] for e in kept[combo]])
                done.add(combo)
                del kept[combo]
    bar.close()
    missing = [c for c in combos if c not in done]
    if missing:
        raise RuntimeError(
            f"could not collect {cfg.demos_per_combo} successful demonstrations of {missing} "
            f"in {cfg.max_passes} passes ({rejected} rejected); the partial data stays in {partial_dir}"
        )
    stats = {"kept": len(combos) * cfg.demos_per_combo, "rejected": rejected, "seconds": time.perf_counter() - t0}
    consolidate(cfg, combos, shards, out, replace, stats)
    shutil.rmtree(partial_dir, ignore_errors=True)
    return out
