"""The small embedded default job (``make run``): the expert on held-out orders via a TorchRL Collector."""

from __future__ import annotations

import time
from functools import partial

import torch
from omegaconf import DictConfig
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, SerialEnv

from wldm.envs import get_suite, make_env
from wldm.envs.metaworld_expert import MetaWorldExpertPolicy


def first_episode_results(combos: list[str], cfg: DictConfig) -> list[dict]:
    """Run one expert episode per combination (batched envs, one Collector) and score it."""
    suite = get_suite(cfg.env.suite)
    for c in combos:
        suite.parse(c)
    makers = [
        partial(make_env, suite=cfg.env.suite, tasks=c, max_episode_steps=cfg.env.max_episode_steps)
        for c in combos
    ]
    env = (ParallelEnv if cfg.parallel else SerialEnv)(len(combos), makers)
    env.set_seed(int(cfg.seed))
    chunk = 100
    collector = Collector(
        env,
        MetaWorldExpertPolicy(seed=int(cfg.seed)),
        frames_per_batch=chunk * len(combos),
        total_frames=-1,
    )
    results: list[dict | None] = [None] * len(combos)
    steps_done = 0
    for batch in collector:  # [n_envs, chunk]
        done = batch["next", "done"].squeeze(-1)
        for i in range(len(combos)):
            if results[i] is None and done[i].any():
                t = int(done[i].nonzero()[0])
                results[i] = {
                    "combo": combos[i],
                    "ordered": int(batch["next", "success_count"][i, t]),
                    "set": int(batch["next", "set_count"][i, t]),
                    "steps": steps_done + t + 1,
                }
        steps_done += chunk
        if all(r is not None for r in results):
            break
    collector.shutdown()
    return results  # type: ignore[return-value]


def run(cfg: DictConfig) -> list[dict]:
    """Print the held-out success-count table of the scripted expert."""
    t0 = time.perf_counter()
    combos = list(cfg.combos)
    results = first_episode_results(combos, cfg)
    suite = get_suite(cfg.env.suite)
    print(f"scripted expert on {len(combos)} orders ({cfg.env.suite}), one episode each")
    print("| order | split | ordered success | set count | steps |")
    print("|---|---|---|---|---|")
    for r in results:
        split = "test" if r["combo"] in suite.test_combos else "train"
        n = suite.combo_length
        print(f"| {r['combo']} | {split} | {r['ordered']}/{n} | {r['set']}/{n} | {r['steps']} |")
    ordered = torch.tensor([float(r["ordered"]) for r in results])
    print(f"mean ordered success count: {ordered.mean():.2f} +- {ordered.std(unbiased=False):.2f}")
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return results
