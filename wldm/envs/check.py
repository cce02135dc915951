"""Acceptance check of a suite's scene and expert: ``python -m wldm.envs.check metaworld --episodes 10``
(or ``kitchen``, or a suite of your own: ``my_suite --import my_pkg.my_suite``).

Runs the scripted expert on every combination of the suite for ``--episodes``
seeds each and prints, per order, how many episodes completed all tasks in the
demonstrated order, the mean steps per task, and the env's steps/s without and
with rendering. It passes if the share of all episodes that complete every task in
order, and that share within each combination, reach the suite's ``required`` and ``required_per_combo``
(:class:`~wldm.envs.registry.SuiteDefinition`).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

import wldm  # noqa: F401  (headless OpenGL before mujoco)
from wldm.config import import_modules
from wldm.envs.factory import make_scene
from wldm.envs.registry import suite_definition
from wldm.envs.tasks import get_suite


def _expert(suite: str, combo: str, seed: int, config: dict | None = None):
    """One episode's expert of ``suite`` with its settings changed by ``config`` (:func:`wldm.envs.expert_config`)."""
    from wldm.envs import expert_config

    policy = suite_definition(suite).expert_class()(config=expert_config(suite, config))
    return policy.make_expert(np.asarray(get_suite(suite).parse(combo)), seed)


@dataclass
class EpisodeResult:
    combo: str
    seed: int
    ordered: int
    steps: int
    completion_step: np.ndarray
    object_contact_steps: int
    stalled_steps: np.ndarray | None = None  # [4] by position in the order (experts that count them, Kitchen's)


def run_expert_episode(env, combo: str, seed: int, render: bool = False, expert: dict | None = None) -> EpisodeResult:
    """One expert episode of ``combo`` with env seed ``seed`` (expert seed derived from it); ``expert``:
    settings of the expert to change (what the env executes is the expert's action, noise included)."""
    obs, info = env.reset(seed=seed, options={"tasks": combo})
    expert = _expert(env.suite.name, combo, 10_000 + seed, expert)
    steps = contact_steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(expert.act(obs, info["task_completed"]))
        steps += 1
        contact_steps += bool(env.object_contacts()) if hasattr(env, "object_contacts") else 0
        if render:
            env.render_frame()
        if terminated or truncated:
            break
    stalled = getattr(expert, "stalled_steps", None)
    return EpisodeResult(
        combo, seed, env.ordered_success_count(), steps, info["task_completion_step"], contact_steps,
        None if stalled is None else stalled.copy(),
    )


@dataclass
class CheckResult:
    """What :func:`check_suite` found: per combination, how many of its episodes completed every task in
    order, out of how many; ``passed`` if the total and every combination reach their required shares."""

    completed: dict[str, tuple[int, int]]  # combo -> (episodes that completed all in order, episodes)
    required: float
    required_per_combo: float

    @property
    def rate(self) -> float:
        return sum(ok for ok, _ in self.completed.values()) / sum(n for _, n in self.completed.values())

    @property
    def failing_combos(self) -> list[str]:
        """The combinations below ``required_per_combo``."""
        return [c for c, (ok, n) in self.completed.items() if ok < self.required_per_combo * n]

    @property
    def passed(self) -> bool:
        return self.rate >= self.required and not self.failing_combos


def stalled_steps_per_task(results: list[EpisodeResult], suite) -> dict[str, float]:
    """Mean stalled reach steps (:attr:`~wldm.envs.kitchen_expert.KitchenExpert.stalled_steps`) per
    episode that has the task, by task letter (those in some combination); ``{}`` if the expert does not
    count them."""
    sums: dict[str, list[int]] = {}
    for r in results:
        if r.stalled_steps is None:
            return {}
        for letter, n in zip(r.combo, r.stalled_steps):
            sums.setdefault(letter, []).append(int(n))
    return {letter: float(np.mean(sums[letter])) for letter in suite.letters if letter in sums}


def print_combinations(results: list[EpisodeResult], combos: list[str], suite) -> dict[str, tuple[int, int]]:
    """Print per combination the episodes that completed every task in order, the steps per episode and the
    mean steps spent on each task; return ``{combo: (completed in order, episodes)}``."""
    print(f"{'order':6} {'success':>9} {'steps':>7} " + " ".join(f"{n[:12]:>13}" for n in suite.task_names))
    completed = {}
    for combo in combos:
        rs = [r for r in results if r.combo == combo]
        ok = sum(r.ordered == len(combo) for r in rs)
        completed[combo] = (ok, len(rs))
        per_task = []
        for task in range(suite.n_tasks):
            durations = []
            for r in rs:  # steps spent on this task: from the previous completion to this one
                order = [suite.letters.index(c) for c in combo]
                if task not in order:
                    continue
                k = order.index(task)
                start = 0 if k == 0 else r.completion_step[order[k - 1]]
                if r.completion_step[task] >= 0 and start >= 0:
                    durations.append(r.completion_step[task] - start)
            per_task.append(f"{np.mean(durations):13.1f}" if durations else f"{'-':>13}")
        print(f"{combo:6} {ok:>4}/{len(rs):<4} {np.mean([r.steps for r in rs]):7.1f} " + " ".join(per_task))
    return completed


def check_suite(
    suite_name: str, episodes: int, combos: list[str], render_episodes: int, image_size: int,
    max_steps: int | None = None, required: float | None = None, required_per_combo: float | None = None,
    expert: dict | None = None,
) -> CheckResult:
    """Run the suite's expert (its settings changed by ``expert``) on ``combos`` x ``episodes`` seeds (0, 1, ...)
    and print what it did (per combination: episodes that completed all tasks in order, steps per episode and
    per task; rates)."""
    suite = get_suite(suite_name)
    env = make_scene(suite_name, combos[0], image_size=image_size, max_episode_steps=max_steps)
    results: list[EpisodeResult] = []
    t0 = time.perf_counter()
    for combo in combos:
        results.extend(run_expert_episode(env, combo, seed, expert=expert) for seed in range(episodes))
    sim_time = time.perf_counter() - t0
    sim_steps = sum(r.steps for r in results)

    t0 = time.perf_counter()
    rendered = [run_expert_episode(env, combos[i % len(combos)], 1000 + i, render=True, expert=expert)
                for i in range(render_episodes)]
    render_time = time.perf_counter() - t0
    render_steps = sum(r.steps for r in rendered)
    env.close()

    completed = print_combinations(results, combos, suite)
    n_ok = sum(r.ordered == suite.combo_length for r in results)
    print(
        "per task, episodes that reached the task and completed it: "
        + ", ".join(
            f"{suite.letters[t]} {sum(r.completion_step[t] >= 0 for r in results if suite.letters[t] in r.combo)}"
            f"/{sum(suite.letters[t] in r.combo for r in results)}"
            for t in range(suite.n_tasks)
        )
    )
    rate = n_ok / len(results)
    definition = suite_definition(suite_name)
    check = CheckResult(completed, definition.required if required is None else required,
                        definition.required_per_combo if required_per_combo is None else required_per_combo)
    all_steps = [r.steps for r in results if r.ordered == suite.combo_length] or [0]
    print(
        f"\nall orders: {n_ok}/{len(results)} episodes ({100 * rate:.1f}%) completed all {suite.combo_length} tasks in order; "
        f"steps per episode mean {np.mean(all_steps):.0f}, p95 {np.percentile(all_steps, 95):.0f}, "
        f"max {np.max(all_steps)} (budget {env.max_episode_steps})"
    )
    touching = [r for r in results if r.object_contact_steps]
    if hasattr(env, "object_contacts"):
        print(
            f"episodes in which one task object touched another: {len(touching)}/{len(results)}"
            + (f" (e.g. {touching[0].combo} seed {touching[0].seed})" if touching else "")
        )
    stalled = stalled_steps_per_task(results, suite)
    if stalled:
        print("reach steps with a still arm (a wait the state does not show), per episode that has the task: "
              + ", ".join(f"{letter} {n:.1f}" for letter, n in stalled.items()))
    print(f"env steps/s without rendering (expert and contact check included): {sim_steps / sim_time:.0f}")
    if render_episodes:
        print(f"env steps/s rendering {image_size}x{image_size} every step: {render_steps / render_time:.0f}")
    return check


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wldm.envs.check", description=__doc__.splitlines()[0])
    parser.add_argument("suite", help="a registered suite: metaworld, kitchen, or one of --import's")
    parser.add_argument("--import", action="append", default=[], dest="imports", metavar="MODULE",
                        help="a module that registers a suite of your own (wldm.envs.register_suite)")
    parser.add_argument("--episodes", type=int, default=10, help="seeds per combination")
    parser.add_argument("--combos", nargs="*", default=None, help="combinations (default: all)")
    parser.add_argument("--render-episodes", type=int, default=3, help="episodes timed with rendering")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--max-steps", type=int, default=None, help="episode budget (default: the env's)")
    parser.add_argument("--expert", nargs="*", default=[], metavar="KEY=VALUE",
                        help="settings of the expert to change, e.g. dart_std=0.05 (values parsed as YAML)")
    args = parser.parse_args(argv)
    import yaml

    changes = {}
    for item in args.expert:
        key, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--expert takes KEY=VALUE, got {item!r}")
        changes[key] = yaml.safe_load(value)
    import_modules(args.imports)
    suite = get_suite(args.suite)
    combos = args.combos or list(suite.all_combos())
    for c in combos:
        suite.parse(c)
    check = check_suite(args.suite, args.episodes, combos, args.render_episodes, args.image_size, args.max_steps,
                        expert=changes)
    if check.passed:
        print("PASS")
        return 0
    if check.rate < check.required:
        print(f"FAIL: {check.rate:.1%} of episodes completed every task in order; required {check.required:.0%}")
    for combo in check.failing_combos:
        ok, n = check.completed[combo]
        print(f"FAIL: {combo} completed {ok}/{n}; required {check.required_per_combo:.0%} of each combination's")
    return 1


if __name__ == "__main__":
    sys.exit(main())
