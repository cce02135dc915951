"""The imitation floor of a dataset: state-only BC told the task order, trained and run on the training combinations.

``wldm floor --data data/kitchen --out outputs/floor/kitchen`` trains
:class:`~wldm.modules.state_bc.StateBCNet` with C-BeT's BeT loss on every step of the
training split, then runs it closed loop on the training combinations (TorchRL collectors,
:func:`wldm.eval.evaluate`) and writes ``floor.json``: the success counts, how often the first
task is done, and the fit. No video is involved, so a dataset whose floor cannot complete the
first task cannot be imitated by a video-conditioned policy either.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from wldm.atomic import write_json_atomic
from wldm.data import load_dataset
from wldm.data.dataset import DemoSplit
from wldm.envs.registry import suite_definition
from wldm.envs.tasks import get_suite
from wldm.lr_schedule import check_lr_schedule, set_lr
from wldm.modules.heads import BeTHead
from wldm.modules.state_bc import StateBCNet, StateBCPolicy
from wldm.modules.tokenizers import STD_FLOOR
from wldm.objectives.state_bc import StateBCLoss
from wldm.provenance import code_stamp
from wldm.train import optimisation_step

CPU = torch.device("cpu")  # (the floor is small: it trains where wldm's tests and tables run)
FLOOR_FILE = "floor.json"  # the record run_floor writes into its out folder


@dataclass
class FloorConfig:
    """Settings of the floor: model, training and the closed-loop evaluation."""

    history: int = 4  # observations per input, the newest last
    standardise: int = 1  # 1: observations standardised by the training data's mean and std; 0: raw
    hidden: int = 256
    layers: int = 2
    steps: int = 20000
    batch_size: int = 512
    lr: float = 1e-3
    lr_schedule: str = "cosine"  # cosine (to zero over the steps) | constant (C-BeT's, as `wldm train` by default)
    weight_decay: float = 0.0
    offset_loss_scale: float = 1000.0
    seed: int = 0
    videos_per_combo: int = 1  # the policy ignores the video: each run is one episode seed
    runs_per_video: int = 4
    max_episode_steps: int | None = None  # default: the suite's budget (1000 Meta-World, 500 Kitchen)
    long_budget: int = 0  # > 0: also run the same episodes with this many steps (is the budget what stops it?)
    hide_dims: str = ""  # observation dims the floor does not see, as "a:b,c:d" (e.g. Kitchen's velocities "9:18,39:59")
    input_noise: float = 0.0  # std (in the data's stds) of Gaussian noise on the training observations, labels kept

    def __post_init__(self) -> None:
        if self.input_noise < 0:
            raise ValueError(f"input_noise must be >= 0 (a std in the data's stds), got {self.input_noise}")
        check_lr_schedule(self.lr_schedule)


def history_windows(split: DemoSplit, history: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every step of ``split`` as ``(observations [S, K, obs_dim], task order [S, N], action [S, A])``.

    Steps before an episode's first are its first observation repeated, as the policy
    fills its history at an episode's start.
    """
    obs_all, act_all = split.steps["observation"], split.steps["action"]
    index, orders = [], []
    for start, length, tasks in zip(split.episodes["start"].tolist(), split.episodes["length"].tolist(),
                                    split.episodes["tasks"]):
        t = torch.arange(start, start + length)  # [T]
        lags = torch.arange(history - 1, -1, -1)  # [K]: oldest first
        index.append((t[:, None] - lags).clamp_min(start))  # [T, K]
        orders.append(tasks.expand(length, -1))
    index = torch.cat(index)
    return obs_all[index.flatten()].reshape(*index.shape, -1).float(), torch.cat(orders), act_all[index[:, -1]].float()


def label_consistency(split: DemoSplit, queries_per_combo: int = 200, seed: int = 0) -> dict:
    """How differently the data labels nearby states: for sampled steps, the nearest step (observations
    standardised by the split's std) of another demonstration of the same combination, and how far apart their actions are.

    Returns the median observation distance of those pairs and, over the closer half of them,
    the mean action distance (L2 over the arm's dimensions, the gripper's excluded where it has
    two: it flips between +-1) and the share of pairs whose labels differ by more than 0.5 on
    some dimension. Labels a state cannot predict (noise, hidden phase) make close states
    differ.
    """
    g = torch.Generator().manual_seed(seed)
    obs_all, act_all = split.steps["observation"], split.steps["action"]
    episodes = split.episodes
    scale = split.observation_statistics()[1].clamp_min(STD_FLOOR)  # [obs_dim]: one metric for every combination
    obs_d, act_d, jump = [], [], []
    for combo in sorted(set(episodes["combo"].tolist())):
        rows = (episodes["combo"] == combo).nonzero().flatten().tolist()
        if len(rows) < 2:
            continue
        index = torch.cat([torch.arange(int(episodes["start"][r]), int(episodes["start"][r] + episodes["length"][r]))
                           for r in rows])
        owner = torch.cat([torch.full((int(episodes["length"][r]),), r) for r in rows])
        obs, act = obs_all[index].float(), act_all[index].float()
        z = obs / scale
        q = torch.randperm(len(index), generator=g)[:queries_per_combo]
        dist = torch.cdist(z[q], z)  # [Q, S]
        dist[owner[q][:, None] == owner[None, :]] = float("inf")  # another demonstration only
        d, nn = dist.min(1)
        arm = act.shape[-1] - 2 if act.shape[-1] > 4 else act.shape[-1]
        obs_d.append(d)
        act_d.append((act[q, :arm] - act[nn, :arm]).norm(dim=-1))
        jump.append((act[q, :arm] - act[nn, :arm]).abs().amax(-1) > 0.5)
    if not obs_d:  # no combination with two demonstrations
        return {"pairs": 0}
    obs_d, act_d, jump = torch.cat(obs_d), torch.cat(act_d), torch.cat(jump)
    close = obs_d <= obs_d.median()
    return {"pairs": int(obs_d.numel()), "median_obs_distance": float(obs_d.median()),
            "close_action_distance": float(act_d[close].mean()), "close_label_jump_rate": float(jump[close].float().mean()),
            "action_distance": float(act_d.mean())}


def hidden_dims(spec: str, obs_dim: int) -> list[int]:
    """The observation dims of ``spec`` (``"a:b,c:d"``, half-open ranges), checked against ``obs_dim``."""
    dims: list[int] = []
    for part in filter(None, (s.strip() for s in spec.split(","))):
        try:
            lo, hi = (int(x) for x in part.split(":"))
        except ValueError:
            raise ValueError(f"hide_dims: expected ranges 'a:b' separated by commas, got {part!r}") from None
        if not 0 <= lo < hi <= obs_dim:
            raise ValueError(f"hide_dims: range {part!r} is outside the {obs_dim} observation dims")
        dims += range(lo, hi)
    return dims


def build_floor(dataset, cfg: FloorConfig) -> tuple[StateBCNet, BeTHead]:
    """The untrained floor for ``dataset``: standardised by its training observations, binned by its k-means."""
    suite = get_suite(dataset.suite)
    mean, std = dataset.train.observation_statistics() if cfg.standardise else (None, None)
    hidden = hidden_dims(cfg.hide_dims, dataset.obs_dim)
    if hidden:
        if std is None:
            raise ValueError("hide_dims needs standardise=1 (a hidden dim is scaled to zero)")
        std[hidden] = float("inf")  # (x - mean) / inf = 0: the input carries nothing of these dims
    net = StateBCNet(dataset.obs_dim, len(suite.task_names), suite.combo_length, cfg.history, cfg.hidden,
                     cfg.layers, mean, std)
    return net, BeTHead(cfg.hidden, dataset.kmeans)


def train_floor(dataset, cfg: FloorConfig, log_every: int = 1000) -> tuple[StateBCPolicy, dict]:
    """Train the floor on every step of the training split; returns the policy and the fit's record."""
    torch.manual_seed(cfg.seed)
    net, head = build_floor(dataset, cfg)
    loss_fn = StateBCLoss(net, head, offset_loss_scale=cfg.offset_loss_scale)
    obs, order, action = history_windows(dataset.train, cfg.history)
    optim = torch.optim.AdamW(loss_fn.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    g = torch.Generator().manual_seed(cfg.seed)
    noise_scale = cfg.input_noise * torch.where(net.obs_std.isfinite(), net.obs_std, 0.0)  # [obs_dim]
    curve, t0 = [], time.perf_counter()
    for step in range(cfg.steps):
        set_lr(optim, cfg.lr, cfg.lr_schedule, step, cfg.steps)
        rows = torch.randint(obs.shape[0], (cfg.batch_size,), generator=g)
        observations = obs[rows]  # [B, K, obs_dim]
        if cfg.input_noise > 0:
            observations = observations + noise_scale * torch.randn(observations.shape, generator=g)
        batch = TensorDict({"observation": observations, "task_order": order[rows], "action": action[rows]},
                           batch_size=[cfg.batch_size])
        out = optimisation_step(loss_fn, loss_fn, optim, batch, CPU, autocast_dtype=None, grad_clip=None)
        if step == 0 or (step + 1) % log_every == 0 or step + 1 == cfg.steps:
            curve.append({"step": step + 1, **{k: v.item() for k, v in out.items()}})
    fit = {"train_steps": int(obs.shape[0]), "seconds": time.perf_counter() - t0, "curve": curve,
           "final": curve[-1] if curve else {}}
    return StateBCPolicy(net.eval(), head.eval()), fit


def run_floor(data: str | Path, out: str | Path, cfg: FloorConfig, progress: bool = True) -> dict:
    """Train the floor on ``data``'s training split, run it on the training combinations, write ``out/floor.json``."""
    from wldm.eval import evaluate

    dataset = load_dataset(data)
    suite = get_suite(dataset.suite)
    consistency = label_consistency(dataset.train, seed=cfg.seed)
    policy, fit = train_floor(dataset, cfg)
    budget = cfg.max_episode_steps or suite_definition(dataset.suite).max_episode_steps
    report = evaluate(policy, dataset, suite=dataset.suite, combos="train", videos_per_combo=cfg.videos_per_combo,
                      runs_per_video=cfg.runs_per_video, max_episode_steps=budget, seed=cfg.seed,
                      progress=progress, label="state BC floor")
    ordered = np.array([e["ordered"] for e in report.episodes])
    longer = None
    if cfg.long_budget > 0:
        policy.reset()
        long = evaluate(policy, dataset, suite=dataset.suite, combos="train", videos_per_combo=cfg.videos_per_combo,
                        runs_per_video=cfg.runs_per_video, max_episode_steps=cfg.long_budget, seed=cfg.seed,
                        progress=progress, label=f"state BC floor, {cfg.long_budget} steps")
        longer = {"max_episode_steps": cfg.long_budget, "summary": long.summary(), "episodes": long.episodes}
    record = {
        "dataset": str(data),
        "dataset_hash": dataset.hash,
        "dataset_config": dataset.meta.get("config", {}),
        "config": asdict(cfg),
        "fit": fit,
        "label_consistency": consistency,
        "summary": report.summary(),
        "first_task_rate": float((ordered >= 1).mean()),
        "all_tasks_rate": float((ordered >= suite.combo_length).mean()),
        "per_combo": report.per_combo(),
        "episodes": report.episodes,
        "eval_seconds": report.seconds,
        "max_episode_steps": budget,
        "longer_budget": longer,
        "code": code_stamp(),
    }
    Path(out).mkdir(parents=True, exist_ok=True)
    write_json_atomic(Path(out) / FLOOR_FILE, record)
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wldm floor", description=__doc__.split("\n")[0])
    parser.add_argument("--data", required=True, help="dataset directory")
    parser.add_argument("--out", required=True, help="folder of floor.json")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads (default: torch's, all cores; 1 beside other jobs)")
    for name, field in FloorConfig.__dataclass_fields__.items():
        kind = {"int": int, "int | None": int, "str": str}.get(field.type, float)
        parser.add_argument(f"--{name.replace('_', '-')}", type=kind, default=field.default)
    args = parser.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            parser.error(f"--threads must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    cfg = FloorConfig(**{k: getattr(args, k) for k in FloorConfig.__dataclass_fields__})
    record = run_floor(args.data, args.out, cfg, progress=not args.no_progress)
    s = record["summary"]
    print(f"floor on the training combinations of {args.data}: ordered {s['ordered_mean']:.2f} ± "
          f"{s['ordered_std']:.2f}, set {s['set_mean']:.2f}, first task {record['first_task_rate']:.2f}, "
          f"all tasks {record['all_tasks_rate']:.2f} (fit: bin accuracy {record['fit']['final'].get('bin_accuracy', 0):.2f}, "
          f"offset MSE {record['fit']['final'].get('offset_mse', 0):.4f}); {Path(args.out) / FLOOR_FILE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
