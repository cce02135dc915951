"""``wldm reproduce tableN``: collect if needed, train each method, evaluate, write the table."""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from wldm.config import load_config

EXPERIMENTS = {"metaworld": "mw", "kitchen": "kitchen"}  # suite -> configs/experiment/<dir> (and data/<dir>)


def _entries(spec) -> list[tuple[str, str, list[str]]]:
    """``(label, method, overrides)`` for each row of a table spec."""
    rows = []
    for item in spec:
        if isinstance(item, str):
            rows.append((item, item, []))
        else:
            rows.append((str(item["label"]), str(item["method"]), [str(o) for o in item.get("overrides", [])]))
    return rows


SCHEDULE_EPOCH_FIELDS = {"delayed": "start", "linear": "epochs"}


def scale_schedules(cfg: DictConfig, factor: float) -> None:
    """Stretch the epoch fields of ``cfg.method``'s alpha schedules by ``factor`` (in place).

    ``--quick`` trains for fewer epochs than the paper; Meta-World's alpha1 (0 for 10
    of 30 epochs, then 1e-3) would otherwise never switch on in a 3-epoch run."""
    for name in ("alpha1", "alpha2"):
        spec = cfg.method.get(name)
        if isinstance(spec, DictConfig) and spec.get("kind") in SCHEDULE_EPOCH_FIELDS:
            field = SCHEDULE_EPOCH_FIELDS[spec.kind]
            spec[field] = float(spec[field]) * factor


def row_config(suite: str, method: str, overrides: list[str], quick_train: list[str]) -> DictConfig:
    """The training config of one table row; a quick profile keeps the schedules' share of the epochs."""
    base = [f"experiment={EXPERIMENTS[suite]}/{method}", *overrides]
    cfg = load_config("train", base + quick_train)
    if quick_train:
        paper_epochs = int(load_config("train", base).epochs)
        scale_schedules(cfg, int(cfg.epochs) / paper_epochs)
    return cfg


def reproduce(table: str, cfg: DictConfig, quick: bool = False, threads: int | None = None) -> Path:
    from wldm.data import load_dataset
    from wldm.data.collect import CollectConfig, collect
    from wldm.eval import evaluate
    from wldm.train import load_checkpoint, parts_from_checkpoint, train

    if table not in cfg.tables:
        raise ValueError(f"unknown table {table!r}; available: {sorted(cfg.tables)}")
    if cfg.suite not in EXPERIMENTS:
        raise ValueError(f"unknown suite {cfg.suite!r}; expected one of {sorted(EXPERIMENTS)}")
    t0 = time.perf_counter()
    data_dir = Path(cfg.dataset or f"data/{EXPERIMENTS[cfg.suite]}")
    if not (data_dir / "meta.json").exists():
        print(f"collecting the {cfg.suite} dataset with the paper's defaults -> {data_dir}")
        collect(CollectConfig(suite=cfg.suite, seed=int(cfg.seed)), data_dir)
    data = load_dataset(data_dir)
    if data.suite != cfg.suite:
        raise ValueError(f"{data_dir} holds a {data.suite!r} dataset; expected suite {cfg.suite!r}")
    out = Path(cfg.out_dir) / (table + ("-quick" if quick else ""))
    ev = OmegaConf.to_container(cfg.eval) | (OmegaConf.to_container(cfg.quick.eval) if quick else {})
    ev["max_episode_steps"] = int(ev.get("max_episode_steps") or data.meta["config"]["max_episode_steps"])
    if not isinstance(ev.get("combos", "test"), str):
        ev["combos"] = list(ev["combos"])
    extra = list(cfg.quick.train) if quick else []
    # runs are shared by the tables of one suite and profile (table2 reuses table1's wldm);
    # resuming refuses a run directory that was trained with another config
    runs = Path(cfg.out_dir) / "runs" / (EXPERIMENTS[cfg.suite] + ("-quick" if quick else ""))
    rows, timings = [], {}
    for label, method, overrides in _entries(cfg.tables[table]):
        run_name = label.replace(" ", "_")
        t = time.perf_counter()
        run_cfg = row_config(cfg.suite, method, [f"dataset={data_dir}", f"out_dir={runs / run_name}",
                                                 f"seed={cfg.seed}", "resume=true", *overrides,
                                                 *([f"threads={threads}"] if threads else [])], extra)
        run_dir = train(run_cfg)
        parts = parts_from_checkpoint(load_checkpoint(run_dir / "last.pt"))
        report = evaluate(parts.policy(), data, suite=cfg.suite, video_frames=parts.config.video_frames,
                          seed=int(cfg.seed), label=label, **ev)
        report.save(run_dir / "eval")
        timings[label] = time.perf_counter() - t
        rows.append(report)
    header = rows[0].markdown().splitlines()[:2]
    lines = header + [r.markdown().splitlines()[2] for r in rows]
    lines.append("")
    lines.append(f"{ev['videos_per_combo']} videos x {ev['runs_per_video']} runs per held-out combination; "
                 f"wall time {time.perf_counter() - t0:.0f} s ("
                 + ", ".join(f"{k}: {v:.0f} s" for k, v in timings.items()) + ")")
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return out / "table.md"


def main(table: str, suite: str, quick: bool, overrides: list[str], threads: int | None = None) -> Path:
    cfg = load_config("reproduce", [f"suite={suite}", *overrides])
    return reproduce(table, cfg, quick=quick, threads=threads)
