"""The small embedded default job (``make run``): collect, train WL-DM and V-BET briefly, evaluate."""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig

from wldm.config import load_config


def run(cfg: DictConfig) -> dict:
    """Run the quickstart; returns ``{label: EvalReport}`` and prints the table."""
    from wldm.data import load_dataset
    from wldm.data.collect import CollectConfig, collect
    from wldm.envs.metaworld_expert import MetaWorldExpertPolicy
    from wldm.eval import evaluate
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.train import train

    t0 = time.perf_counter()
    out = Path(cfg.out_dir)
    data_dir = out / "data"
    if not (data_dir / "meta.json").exists():
        print(f"[1/3] collecting {cfg.collect.demos_per_combo} expert demos of each of the 24 orders -> {data_dir}")
        collect(
            CollectConfig(demos_per_combo=int(cfg.collect.demos_per_combo), workers=int(cfg.collect.workers),
                          seed=int(cfg.seed)),
            data_dir,
        )
    data = load_dataset(data_dir)
    print(f"      {data.meta['n_episodes']} demos, {data.meta['n_steps']} steps; train {len(data.train)}, test {len(data.test)}")
    reports = {}
    ev = dict(videos_per_combo=int(cfg.eval.videos_per_combo), runs_per_video=int(cfg.eval.runs_per_video),
              max_episode_steps=int(cfg.eval.max_episode_steps), seed=int(cfg.seed), progress=False)
    for method in cfg.methods:
        print(f"[2/3] training {method}")
        run_dir = train(load_config("train", [
            "experiment=mw", f"method={method}", f"dataset={data_dir}", f"out_dir={out / 'runs' / method}",
            f"seed={cfg.seed}", *cfg.train,
        ]))
        state = load_checkpoint(run_dir / "last.pt")
        parts = parts_from_checkpoint(state)
        print(f"[3/3] evaluating {method} on the held-out orders")
        policy = parts.policy(sample=bool(cfg.eval.get("sample", False)), seed=int(cfg.seed))
        reports[method] = evaluate(policy, data, video_frames=parts.config.video_frames, label=method, **ev)
        reports[method].save(run_dir / "eval")
    reports["expert"] = evaluate(MetaWorldExpertPolicy(seed=int(cfg.seed)), data, label="expert", **ev)
    print("\nordered success count on the 7 held-out orders "
          f"({ev['videos_per_combo']} video x {ev['runs_per_video']} run each; the paper uses 3 x 10):\n")
    lines = list(reports.values())[0].markdown().splitlines()[:2]
    for r in reports.values():
        lines.append(r.markdown().splitlines()[2])
    print("\n".join(lines))
    print(f"\nwall time {time.perf_counter() - t0:.0f} s; runs, logs and tables under {out}")
    return reports
