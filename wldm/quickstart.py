"""The small embedded default job (``make run``): collect, train WL-DM and V-BET briefly, evaluate them,
and evaluate the quick-profile policies committed in ``wldm/assets/quickstart`` beside them."""

from __future__ import annotations

import json
import time
from pathlib import Path

from omegaconf import DictConfig

from wldm.config import load_config
from wldm.data.storage import content_hash

PRETRAINED_DIR = Path(__file__).resolve().parent / "assets" / "quickstart"
MANIFEST = "manifest.json"
EXPORT_COMMAND = ("wldm reproduce table1 --quick --jobs 2 --seeds 3 && "
                  "wldm quickstart --export outputs/reproduce/runs/mw-quick")


def export_pretrained(runs: str | Path, methods=("wldm", "vbet"), out: str | Path = PRETRAINED_DIR) -> Path:
    """Export the policies of ``runs/<method>/last.pt`` (a reproduce runs directory) to ``out`` with a
    manifest of what each is: its file's SHA-256, its training config's, its dataset's hash, its step."""
    from wldm.atomic import write_json_atomic
    from wldm.checkpoint import export_policy
    from wldm.data.storage import file_sha256
    from wldm.provenance import code_stamp

    out = Path(out)
    entries = {}
    for method in methods:
        state = export_policy(Path(runs) / method / "last.pt", out / f"{method}.pt")
        entries[method] = {"file": f"{method}.pt", "sha256": file_sha256(out / f"{method}.pt"),
                           "config_sha256": content_hash(state["config"]), "dataset_hash": state["dataset_hash"],
                           "step": state["step"], "seed": state["seed"], "source_sha256": state["exported_from"]["sha256"]}
    write_json_atomic(out / MANIFEST, {"made_by": EXPORT_COMMAND, **code_stamp(), "policies": entries})
    return out


def load_pretrained(method: str, directory: str | Path = PRETRAINED_DIR) -> dict:
    """The committed policy of ``method``, after checking it is the file its manifest names: its SHA-256,
    its training config's and its dataset's hash (``ValueError`` naming what differs)."""
    from wldm.checkpoint import load_checkpoint
    from wldm.data.storage import file_sha256

    directory = Path(directory)
    manifest = json.loads((directory / MANIFEST).read_text())
    if method not in manifest["policies"]:
        raise ValueError(f"no committed {method!r} policy in {directory}; it holds {sorted(manifest['policies'])}")
    entry = manifest["policies"][method]
    path = directory / entry["file"]
    if file_sha256(path) != entry["sha256"]:
        raise ValueError(f"{path} is not the file its manifest names (SHA-256 differs): made by `{manifest['made_by']}`")
    state = load_checkpoint(path)
    for what, value in (("config_sha256", content_hash(state["config"])), ("dataset_hash", state["dataset_hash"])):
        if value != entry[what]:
            raise ValueError(f"{path}: its {what} {value[:12]} is not its manifest's {entry[what][:12]}")
    return state


def quickstart_data(cfg: DictConfig, data_dir: Path):
    """The quickstart's dataset at ``data_dir``, collected first if it is not there."""
    from wldm.data import load_dataset
    from wldm.data.collect import CollectConfig, collect

    if not (data_dir / "meta.json").exists():
        print(f"[1/4] collecting {cfg.collect.demos_per_combo} expert demos of each order -> {data_dir}")
        collect(
            CollectConfig(demos_per_combo=int(cfg.collect.demos_per_combo), workers=int(cfg.collect.workers),
                          seed=int(cfg.seed), combos=list(cfg.collect.get("combos") or []) or None),
            data_dir,
        )
    data = load_dataset(data_dir)
    print(f"      {data.meta['n_episodes']} demos, {data.meta['n_steps']} steps; train {len(data.train)}, test {len(data.test)}")
    return data


def brief_run(cfg: DictConfig, method: str, data, data_dir: Path, out: Path, ev: dict, sample: bool):
    """``method`` trained briefly on ``data`` (retrained each time) and evaluated on the held-out orders."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.eval import evaluate
    from wldm.train import train

    print(f"[2/4] training {method} briefly")
    run_dir = train(load_config("train", [
        "experiment=mw", f"method={method}", f"dataset={data_dir}", f"out_dir={out / 'runs' / method}",
        f"seed={cfg.seed}", "overwrite=true", *cfg.train,  # the quickstart's own brief runs, retrained each time
    ]))
    parts = parts_from_checkpoint(load_checkpoint(run_dir / "last.pt"))
    print(f"      evaluating {method} on the held-out orders")
    policy = parts.policy(sample=sample, seed=int(cfg.seed))
    report = evaluate(policy, data, video_frames=parts.config.video_frames, label=method, **ev)
    report.save(run_dir / "eval")
    return report


def run(cfg: DictConfig) -> dict:
    """Run the quickstart; returns ``{label: EvalReport}`` and prints the tables."""
    from wldm.checkpoint import parts_from_checkpoint
    from wldm.envs import expert_policy
    from wldm.eval import evaluate

    t0 = time.perf_counter()
    out = Path(cfg.out_dir)
    data_dir = out / "data"
    data = quickstart_data(cfg, data_dir)
    reports, checks = {}, {}
    ev = dict(videos_per_combo=int(cfg.eval.videos_per_combo), runs_per_video=int(cfg.eval.runs_per_video),
              max_episode_steps=int(cfg.eval.max_episode_steps), seed=int(cfg.seed), progress=False)
    sample = bool(cfg.eval.get("sample", False))
    for method in cfg.methods:
        reports[method] = brief_run(cfg, str(method), data, data_dir, out, ev, sample)
    pre = cfg.get("pretrained") or {}
    held = dict(ev, videos_per_combo=int(pre.get("videos_per_combo", 1)), runs_per_video=int(pre.get("runs_per_video", 2)))
    for method in pre.get("methods") or []:
        state = load_pretrained(str(method))
        parts = parts_from_checkpoint(state)
        label = f"{method} (committed, {state['step']} steps)"
        print(f"[3/4] evaluating the committed quick-profile {method} on the held-out and the training orders")
        policy = lambda: parts.policy(sample=sample, seed=int(cfg.seed))  # noqa: E731
        reports[label] = evaluate(policy(), data, video_frames=parts.config.video_frames, label=label, **held)
        checks[label] = evaluate(policy(), data, combos=list(data.train.combos), video_frames=parts.config.video_frames,
                                 label=label, **dict(held, runs_per_video=1))
        if pre.get("video") and method == pre["methods"][0]:
            gif = rollout_gif(parts, data, out / "videos", sample=sample, seed=int(cfg.seed),
                              budget=int(cfg.eval.max_episode_steps))
    reports["expert"] = evaluate(expert_policy(data.suite, seed=int(cfg.seed)), data, label="expert", **ev)
    checks["expert"] = evaluate(expert_policy(data.suite, seed=int(cfg.seed)), data, combos=list(data.train.combos),
                                label="expert", **dict(held, runs_per_video=1))
    print(f"\n[4/4] ordered success count (tasks completed in the demonstrated order, of 4) on the "
          f"{len(data.test.combos)} held-out orders;"
          f" the brief runs {ev['videos_per_combo']} x {ev['runs_per_video']} episodes per order, the committed "
          f"policies and the expert {held['videos_per_combo']} x {held['runs_per_video']} (the paper: 3 x 10):\n")
    print(_table(reports))
    if checks:
        print(f"\n... and on the {len(data.train.combos)} training orders, 1 episode each:\n")
        print(_table(checks, per_combo=False))
    if pre.get("video") and pre.get("methods"):
        print(f"\nrollout of the committed {pre['methods'][0]} beside its demonstration: {gif}")
    print(f"\nwall time {time.perf_counter() - t0:.0f} s; runs, logs and tables under {out}")
    return reports | {f"{k} (training orders)": v for k, v in checks.items()}


def _table(reports: dict, per_combo: bool = True) -> str:
    """The reports' ordered rows under one header (per combination, or only the Avg)."""
    if per_combo:
        first = next(iter(reports.values())).markdown().splitlines()
        return "\n".join(first[:2] + [r.markdown().splitlines()[2] for r in reports.values()])
    lines = ["| method | ordered Avg | set Avg |", "|---|---|---|"]
    for label, r in reports.items():
        s = r.summary()
        lines.append(f"| {label} | {s['ordered_mean']:.2f} ± {s['ordered_std']:.2f} | {s['set_mean']:.2f} ± {s['set_std']:.2f} |")
    return "\n".join(lines)


def rollout_gif(parts, data, out: Path, *, sample: bool, seed: int, budget: int) -> Path:
    """One episode of ``parts``' policy on the first held-out order, beside its demonstration, as a GIF."""
    from wldm.eval.run import first_demo
    from wldm.eval.video import demo_frames, record_rollout, side_by_side

    combo = data.test.combos[0]
    split, index = first_demo(data, combo)
    ro = record_rollout(parts.policy(sample=sample, seed=seed), split, index, seed=seed, max_episode_steps=budget,
                        size=96, video_frames=parts.config.video_frames, frames=parts.config.frames)
    return side_by_side(demo_frames(split, index, size=96), ro["frames"], ro["success_count"], combo,
                        out / f"{combo}.gif")
