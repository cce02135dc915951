"""Held-out success-count evaluation with TorchRL collectors (paper protocol: 3 videos x 10 runs per combination).

Each test combination gets its own env slot in one batched env, so the policy runs
on a batch; every slot runs a fixed plan of episodes (demo video ``v``, run ``r``,
episode seed from ``(seed, combo, v, r)``), so two evaluations of one checkpoint
agree exactly, whatever the env backend or the number of worker processes.

Env backends: ``"batched"`` (default: one :class:`~wldm.envs.batched.MultiTaskBatchEnv`
stepping all scenes in-process, one TensorDict per batch step), ``"serial"``
(``SerialEnv`` of per-scene :func:`~wldm.envs.make_env`) and ``"parallel"``
(``ParallelEnv``, one process per scene). ``workers=k`` splits the slots over ``k``
processes of a :class:`~torchrl.collectors.MultiSyncCollector` (each its own policy
copy and batched env).
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from wldm.atomic import atomic_path, write_json_atomic, write_text_atomic
from wldm.collectors import shutdown_collector
from wldm.envs.registry import DEFAULT_SUITE, suite_definition
from wldm.envs.tasks import Suite, get_suite


def episode_seed(seed: int, combo_index: int, video: int, run: int) -> int:
    return int(np.random.SeedSequence([seed, 7919, combo_index, video, run]).generate_state(1)[0] & 0x7FFFFFFF)


def completion_order(completion_step: torch.Tensor, spec: Suite) -> str:
    """The scene's tasks an episode completed, as letters in the order it completed them (``"MKB"``;
    tasks outside the demonstrated sequence included), from its ``task_completion_step`` ``[n_tasks]``
    (negative: never). Shows what a policy did instead of the demonstrated order."""
    steps = completion_step.tolist()
    done = sorted((s, task) for task, s in enumerate(steps) if s >= 0)
    return spec.format([task for _, task in done])


@dataclass
class EvalReport:
    """Per-episode results and their per-combination summary."""

    suite: str
    combos: list[str]
    episodes: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    label: str = "policy"
    batch_seconds: list[float] = field(default_factory=list)  # arrival of each collector batch, from the start
    provenance: dict = field(default_factory=dict)  # what was evaluated, how, by which code (wldm.provenance)

    def per_combo(self) -> dict[str, dict[str, float]]:
        """Per combination, the mean of every registered episode metric (:mod:`wldm.eval.metrics`) and
        the number of episodes."""
        from wldm.eval.metrics import METRICS

        out = {}
        for c in self.combos:
            eps = [e for e in self.episodes if e["combo"] == c]
            out[c] = {name: float(np.mean([metric(e) for e in eps])) for name, metric in METRICS.items()}
            out[c]["episodes"] = len(eps)
        return out

    def summary(self) -> dict[str, float]:
        """Mean +- std over combinations of the per-combination means (the paper's Avg), per metric:
        ``ordered_mean``, ``ordered_std``, ``set_mean``, ``set_std``, and those of any registered one."""
        from wldm.eval.metrics import METRICS

        pc = self.per_combo()
        out = {}
        for name in METRICS:
            values = np.array([v[name] for v in pc.values()])
            out[f"{name}_mean"], out[f"{name}_std"] = float(values.mean()), float(values.std())
        return out

    def markdown(self) -> str:
        """Table 1 layout: one row, the test combinations as columns, then Avg."""
        pc, s = self.per_combo(), self.summary()
        head = "| method | " + " | ".join(self.combos) + " | Avg |"
        sep = "|---" * (len(self.combos) + 2) + "|"
        ordered = " | ".join(f"{pc[c]['ordered']:.2f}" for c in self.combos)
        sets = " | ".join(f"{pc[c]['set']:.2f}" for c in self.combos)
        return "\n".join(
            [
                head,
                sep,
                f"| {self.label} (ordered) | {ordered} | {s['ordered_mean']:.2f} ± {s['ordered_std']:.2f} |",
                f"| {self.label} (set) | {sets} | {s['set_mean']:.2f} ± {s['set_std']:.2f} |",
            ]
        )

    @classmethod
    def load(cls, out_dir: str | Path) -> "EvalReport":
        """The report that :meth:`save` wrote to ``out_dir`` (its ``results.json``)."""
        import json

        return cls.from_saved(json.loads((Path(out_dir) / "results.json").read_text()))

    @classmethod
    def from_saved(cls, saved: dict) -> EvalReport:
        """The report whose ``results.json`` content (:meth:`save`) is ``saved``."""
        return cls(suite=saved["suite"], combos=list(saved["combos"]), episodes=saved["episodes"],
                   seconds=float(saved["seconds"]), label=saved["label"],
                   batch_seconds=list(saved.get("batch_seconds", [])), provenance=saved.get("provenance", {}))

    def relabel(self, label: str) -> EvalReport:
        """This report named ``label``, in its provenance's protocol too (a label fixes no episode); returns it."""
        self.label = label
        if "protocol" in self.provenance:
            self.provenance = self.provenance | {"protocol": self.provenance["protocol"] | {"label": label}}
        return self

    def save(self, out_dir: str | Path) -> Path:
        """``results.json`` (summary + per combination), ``episodes.csv`` and ``table.md``; atomic writes."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(
            out / "results.json",
            {"label": self.label, "suite": self.suite, "combos": self.combos, "per_combo": self.per_combo(),
             "summary": self.summary(), "seconds": self.seconds, "batch_seconds": self.batch_seconds,
             "provenance": self.provenance, "episodes": self.episodes},
        )
        with atomic_path(out / "episodes.csv") as tmp, open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(self.episodes[0].keys()))
            writer.writeheader()
            writer.writerows(self.episodes)
        write_text_atomic(out / "table.md", self.markdown() + "\n")
        return out


BACKENDS = ("batched", "serial", "parallel")


def split_combos(dataset, side: str) -> list[str]:
    """The combinations of ``dataset``'s ``side`` (``"test"`` or ``"train"``: the suite's split, or a named
    re-split, ``load_dataset(split=)``) in the order :func:`evaluate` numbers them (episode seeds depend on it):
    held out in the order the suite lists them (the columns of the paper's tables), training as stored."""
    spec = get_suite(dataset.suite)
    combos = list(getattr(dataset, side).combos)
    if side == "test":
        listed = spec.split_test_combos(dataset.split_name) if dataset.split_name else spec.test_combos
        combos.sort(key=lambda c: listed.index(c) if c in listed else len(listed))
    if not combos:
        raise ValueError(f"{dataset.path} has no {side} combinations to evaluate; expected a dataset with "
                         f"demonstrations of its {side} split (held out: {list(dataset.meta['split']['test'])})")
    return combos


def make_eval_env(slots: list[dict], shared: dict, backend: str = "batched"):
    """One env over ``slots`` (``make_env`` arguments per slot, ``shared`` by all): batch ``[len(slots)]``."""
    from torchrl.envs import ParallelEnv, SerialEnv

    from wldm.envs import make_env
    from wldm.envs.batched import make_batched_env

    if backend == "batched":
        return make_batched_env(slots, **shared)
    makers = [partial(make_env, **slot, **shared) for slot in slots]
    return (ParallelEnv if backend == "parallel" else SerialEnv)(len(makers), makers)


def split_slots(n: int, workers: int) -> list[range]:
    """Contiguous shares of ``n`` items over ``workers`` parts (processes, env slots); sizes differ by at most one."""
    if workers <= 0:
        raise ValueError(f"workers must be positive, got {workers}")
    workers = min(workers, n)
    bounds = np.linspace(0, n, workers + 1).round().astype(int)
    return [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def make_collector(policy, slots: list[dict], shared: dict, backend: str, workers: int, frames_per_batch: int):
    """A TorchRL collector over the eval slots: ``Collector`` in this process (``workers=1``), else a
    ``MultiSyncCollector`` whose worker ``k`` steps a contiguous share of the slots; either way
    each batch holds ``[len(slots), frames_per_batch]`` frames, slots in order."""
    from torchrl.collectors import Collector, MultiSyncCollector

    shares = split_slots(len(slots), workers)
    # one device for policy, envs and storage: the collector then copies nothing between steps
    device = next((p.device for p in policy.parameters()), None)
    # a policy without parameters (the expert, a constant) runs wherever its inputs are
    placement = {"device": device or torch.device("cpu"), "trust_policy": device is None}
    if len(shares) == 1:
        env = make_eval_env(slots, shared, backend)
        return Collector(env, policy, frames_per_batch=frames_per_batch * len(slots), total_frames=-1, **placement)
    fns = [partial(make_eval_env, [slots[i] for i in share], shared, backend) for share in shares]
    return MultiSyncCollector(
        fns, policy, frames_per_batch=[frames_per_batch * len(share) for share in shares], total_frames=-1,
        cat_results=0, **placement,
    )


def evaluate(
    policy,
    dataset=None,
    *,
    suite: str | None = None,
    combos: str | list[str] = "test",
    videos_per_combo: int = 3,
    runs_per_video: int = 10,
    frames: str = "state",
    video_frames: int = 64,
    max_episode_steps: int | None = None,
    seed: int = 0,
    parallel: bool = False,
    backend: str | None = None,
    workers: int = 1,
    envs_per_combo: int | None = None,
    frames_per_batch: int | None = None,
    progress: bool = True,
    label: str = "policy",
) -> EvalReport:
    """Run ``policy`` on each combination, conditioned on the dataset's demonstrations of it.

    Args:
        policy: a TorchRL policy reading ``("demo", "video")`` (e.g. ``parts.policy()``).
        dataset: a :class:`~wldm.data.DemoDataset` or its path (default: the suite's, ``data/mw`` for
            Meta-World); videos come from its test split (held-out combinations), or its
            train split for training combinations.
        suite: the dataset's registered suite (:func:`wldm.envs.register_suite`; ``None``: the dataset's, or
            Meta-World's when no dataset is given).
        combos: ``"test"`` (the dataset's held-out combinations: the suite's, or those of
            its named re-split), ``"train"``, or a list.
        videos_per_combo, runs_per_video: the protocol (paper: 3 x 10).
        max_episode_steps: the step budget (``None``: the one the dataset was collected with).
        parallel: shorthand for ``backend="parallel"``.
        backend: ``"batched"`` (default), ``"serial"`` or ``"parallel"`` (see the module doc).
        workers: processes of a ``MultiSyncCollector`` sharing the slots (``1``: this process).
        envs_per_combo: env slots sharing each combination's episodes (contiguous shares of
            its video x run plan), so the policy runs on a larger batch; ``None``: one slot
            per video. Each episode is fixed by its seed and video, so the layout changes
            only float rounding inside the batched policy.
        frames_per_batch: collector steps per env between result checks (default 100,
            10 for pixel videos: the collector stores the conditioning video at every step).
    """
    dataset, definition = dataset_and_suite(dataset, suite)
    backend = backend or ("parallel" if parallel else "batched")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    plan = plan_episodes(dataset, combos, videos_per_combo, runs_per_video, frames, seed, envs_per_combo)
    if max_episode_steps is None:
        max_episode_steps = int(dataset.meta.get("config", {}).get("max_episode_steps") or definition.max_episode_steps)
    # worker processes get the definition: unpickling it imports a user's suite module
    shared = dict(suite=definition, max_episode_steps=max_episode_steps, demo_frames=video_frames,
                  demo_sequential=True)
    if hasattr(policy, "reset"):
        policy.reset()
    if frames_per_batch is None:
        frames_per_batch = 10 if frames == "pixels" else 100
    report = EvalReport(definition.name, plan.combos, label=label)
    collector = make_collector(policy, plan.slots, shared, backend, workers, frames_per_batch)
    return run_episodes(collector, plan, definition.tasks, report, progress)


def run_episodes(collector, plan: EpisodePlan, spec: Suite, report: EvalReport, progress: bool) -> EvalReport:
    """Run ``plan`` through ``collector`` (shut down after), its episodes recorded in ``report``, sorted by
    combination, video and run."""
    bar = tqdm(total=plan.n_episodes, desc=f"eval {report.label}", disable=not progress, unit="episode")
    t0 = time.perf_counter()
    try:
        # inference mode: no autograd bookkeeping in the policy nor in the collector's buffers
        with torch.inference_mode():
            tally_episodes(collector, plan, spec, report, bar, t0)
    finally:
        shutdown_collector(collector)
        bar.close()
    report.episodes.sort(key=lambda e: (plan.combos.index(e["combo"]), e["video"], e["run"]))
    report.seconds = time.perf_counter() - t0
    return report


def dataset_and_suite(dataset, suite: str | None):
    """``(dataset, its suite's definition)``: ``dataset`` loaded if a path (``None``: the suite's default
    dataset, Meta-World's without a suite), and refused if it is not of ``suite``."""
    if dataset is None or isinstance(dataset, (str, Path)):
        from wldm.data import load_dataset

        dataset = load_dataset(dataset or suite_definition(suite or DEFAULT_SUITE).default_dataset)
    if suite is not None and dataset.suite != suite:
        raise ValueError(f"the dataset is of suite {dataset.suite!r}, not {suite!r}")
    return dataset, suite_definition(dataset.suite)


@dataclass
class EpisodePlan:
    """The episodes of an evaluation, laid out over env slots: per slot its ``make_env`` arguments (its
    combination, episode seeds and demonstration videos), its ``(video, run)`` episodes in order, and its
    combination."""

    combos: list[str]
    slots: list[dict] = field(default_factory=list)
    episodes: list[list[tuple[int, int]]] = field(default_factory=list)  # per slot
    slot_combo: list[str] = field(default_factory=list)

    @property
    def n_episodes(self) -> int:
        return sum(len(e) for e in self.episodes)


def plan_episodes(dataset, combos: str | list[str], videos_per_combo: int, runs_per_video: int, frames: str,
                  seed: int, envs_per_combo: int | None) -> EpisodePlan:
    """Each combination's ``videos_per_combo x runs_per_video`` episodes (arguments as :func:`evaluate`), in
    contiguous shares over ``envs_per_combo`` slots (``None``: one per video); episode seeds depend only on
    ``(seed, combination index, video, run)``, so the layout does not change which episodes run."""
    spec = get_suite(dataset.suite)
    if combos in ("test", "train"):
        combos = split_combos(dataset, combos)
    combos = [spec.format(spec.parse(c)) for c in combos]
    if videos_per_combo <= 0 or runs_per_video <= 0:
        raise ValueError("videos_per_combo and runs_per_video must be positive")
    per_combo = videos_per_combo if envs_per_combo is None else int(envs_per_combo)
    if not 1 <= per_combo <= videos_per_combo * runs_per_video:
        raise ValueError(f"envs_per_combo must be in [1, videos x runs = {videos_per_combo * runs_per_video}], "
                         f"got {envs_per_combo}")
    plan = EpisodePlan(combos)
    for ci, c in enumerate(combos):
        split = dataset.test if c in dataset.test.combos else dataset.train
        videos = split.demo_videos(frames=frames, combo=c)
        if len(videos) < videos_per_combo:
            raise ValueError(f"{c}: the dataset has {len(videos)} demonstrations, {videos_per_combo} requested")
        runs = [(v, r) for v in range(videos_per_combo) for r in range(runs_per_video)]
        for share in split_slots(len(runs), per_combo):
            part = [runs[i] for i in share]
            plan.episodes.append(part)
            plan.slot_combo.append(c)
            plan.slots.append(dict(tasks=c, episode_plan=[(c, episode_seed(seed, ci, v, r)) for v, r in part],
                                   demos=[videos[v] for v, _ in part]))
    return plan


def tally_episodes(collector, plan: EpisodePlan, spec: Suite, report: EvalReport, bar, t0: float) -> None:
    """Read ``collector``'s batches until every slot has run its planned episodes; append one record per
    episode to ``report.episodes`` (its combination, video, run, counts, steps and completion order)."""
    n_slots = len(plan.slots)
    finished = [0] * n_slots
    steps_in_episode = [0] * n_slots
    for batch in collector:
        report.batch_seconds.append(time.perf_counter() - t0)
        done = batch["next", "done"].reshape(n_slots, -1)  # [slots, T]
        ordered = batch["next", "success_count"].reshape(n_slots, -1)
        sets = batch["next", "set_count"].reshape(n_slots, -1)
        completion = batch["next", "task_completion_step"].reshape(n_slots, done.shape[1], -1)  # [slots, T, tasks]
        for w in range(n_slots):
            last = -1
            for t in done[w].nonzero().flatten().tolist():
                steps_in_episode[w] += t - last
                last = t
                if finished[w] < len(plan.episodes[w]):
                    v, r = plan.episodes[w][finished[w]]
                    report.episodes.append(
                        {"combo": plan.slot_combo[w], "video": v, "run": r, "ordered": int(ordered[w, t]),
                         "set": int(sets[w, t]), "steps": steps_in_episode[w],
                         "completed": completion_order(completion[w, t], spec)}
                    )
                    bar.update(1)
                finished[w] += 1
                steps_in_episode[w] = 0
            steps_in_episode[w] += done.shape[1] - 1 - last
        if all(f >= len(e) for f, e in zip(finished, plan.episodes)):
            return
