"""What a table is: its rows and their training configs, run directories, datasets, seeds, bins and evaluation protocol."""

from __future__ import annotations

import re
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from wldm.config import load_config
from wldm.envs.registry import suite_definition
from wldm.envs.tasks import get_suite



def experiment_of(suite: str) -> str:
    """The suite's training config ``configs/experiment/<name>.yaml``, also the name in its tables' folders
    and its default dataset ``data/<name>`` (e.g. ``mw``: :attr:`~wldm.envs.registry.SuiteDefinition.experiment`)."""
    return suite_definition(suite).experiment


def table_entries(spec) -> list[tuple[str, str, list[str]]]:
    """``(label, method, overrides)`` for each row of a table spec (a row's ``data`` becomes ``dataset=``)."""
    rows = []
    for item in spec:
        if isinstance(item, str):
            rows.append((item, item, []))
        else:
            data = [f"dataset={item['data']['path']}"] if item.get("data") else []
            rows.append((str(item["label"]), str(item["method"]), data + [str(o) for o in item.get("overrides", [])]))
    return rows


def select_rows(table: str, spec, labels: list[str]) -> list:
    """The rows of a table spec labelled ``labels``, in that order (``wldm reproduce --row LABEL``): a grid's
    cells can run in the order a measurement needs, each entry unchanged, so that its run is the one the
    whole table trains and reads back."""
    by_label = {label: item for item, (label, _, _) in zip(spec, table_entries(spec))}
    unknown = [label for label in labels if label not in by_label]
    if unknown:
        raise ValueError(f"table {table!r} has no row {unknown[0]!r}; its rows: {list(by_label)}")
    if len(set(labels)) < len(labels):
        raise ValueError(f"--row names a row twice: {labels}")
    return [by_label[label] for label in labels]


def row_datasets(spec, default: Path) -> dict[Path, dict]:
    """The datasets a table's rows train on, each with its collection settings beyond the paper's defaults
    (``{}`` for the default dataset; a row's ``data: {path: ..., demos_per_combo: 40}`` for its own)."""
    out: dict[Path, dict] = {}
    for item in spec:
        data = None if isinstance(item, str) else item.get("data")
        if not data:
            out.setdefault(default, {})
            continue
        settings = {k: v for k, v in OmegaConf.to_container(data).items() if k != "path"}
        path = Path(str(data["path"]))
        if out.setdefault(path, settings) != settings:
            raise ValueError(f"rows collect {path} with different settings: {out[path]} and {settings}")
    return out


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


def row_config(suite: str, method: str, overrides: list[str], extra_train: list[str]) -> DictConfig:
    """The training config of one table row, ``extra_train`` (the profile's overrides: quick epochs, precision)
    last; where they change the epochs, the alpha schedules keep their share of them."""
    base = [f"experiment={experiment_of(suite)}", f"method={method}", *overrides]
    cfg = load_config("train", base + extra_train)
    paper_epochs = int(load_config("train", base).epochs)
    if int(cfg.epochs) != paper_epochs:
        scale_schedules(cfg, int(cfg.epochs) / paper_epochs)
    return cfg


def schedules_never_on(cfg: DictConfig) -> list[str]:
    """The alpha schedules of ``cfg.method`` that are delayed past the run's last epoch (never switched on)."""
    from wldm.objectives.schedules import Delayed, as_schedule

    out = []
    for name in ("alpha1", "alpha2"):
        spec = cfg.method.get(name)
        if spec is None:  # a method without this term
            continue
        schedule = as_schedule(OmegaConf.to_container(spec) if isinstance(spec, DictConfig) else spec)
        if isinstance(schedule, Delayed) and schedule.value != 0 and schedule.start >= int(cfg.epochs):
            out.append(f"{name} (delayed, on from epoch {float(schedule.start):g})")
    return out


LENGTH_KEYS = ("epochs", "max_steps")  # how long a run trains: resumable, but a row of another length trains another run


def check_rows(table: str, suite: str, entries: list[tuple[str, str, list[str]]], extra_train: list[str]) -> None:
    """Every row's training config composes (known method, valid overrides, a known ``lr_schedule``),
    switches its alphas on within its epochs and trains something no other row of the table trains (a
    profile's overrides, e.g. ``--quick``'s epochs and width, can erase what sets two rows apart); raises
    ``ValueError`` naming the row, before anything is collected or trained."""
    from wldm.config import CONFIG_DIR, config_dirs
    from wldm.lr_schedule import check_lr_schedule
    from wldm.train import config_differences

    methods = sorted({p.stem for d in [CONFIG_DIR, *config_dirs()] for p in (d / "method").glob("*.yaml")})
    trained: dict[str, dict] = {}  # label -> its resolved config, as a checkpoint holds it
    for label, method, overrides in entries:
        if method not in methods:
            raise ValueError(f"table {table!r}, row {label!r}: unknown method {method!r} for suite {suite!r}; "
                             f"expected one of {methods}")
        try:
            cfg = row_config(suite, method, overrides, extra_train)
        except Exception as e:
            raise ValueError(f"table {table!r}, row {label!r} (method {method!r}): {e}") from None
        try:
            if cfg.get("split"):
                get_suite(suite).split_test_combos(str(cfg.split))
            check_lr_schedule(str(cfg.lr_schedule))
        except ValueError as e:
            raise ValueError(f"table {table!r}, row {label!r}: {e}") from None
        never = schedules_never_on(cfg)
        if never:
            raise ValueError(
                f"table {table!r}, row {label!r}: {', '.join(never)} never switches on in a {int(cfg.epochs)}-epoch "
                f"{suite} run; expected a start before the last epoch (the alpha grid of table8 is the paper's "
                f"Meta-World one, 30 epochs)")
        saved = OmegaConf.to_container(cfg, resolve=True)
        for other, config in trained.items():
            # a row's own data (``dataset=``) is a path here: the checkpoints compare datasets by their hash
            if not config_differences(config, cfg) and all(config.get(k) == saved.get(k)
                                                            for k in (*LENGTH_KEYS, "dataset")):
                extra = f" under the profile's overrides {extra_train}" if extra_train else ""
                raise ValueError(f"table {table!r}: rows {other!r} and {label!r} train the same run{extra}; "
                                 f"expected each row to train something of its own")
        trained[label] = saved


def run_name(label: str) -> str:
    """A row's run directory name: its label with anything but letters, digits and ``._+-`` as ``_``
    (``"wldm a1=1e-3 a2=10"`` -> ``"wldm_a1_1e-3_a2_10"``; ``=`` would break the override)."""
    return re.sub(r"[^\w.+-]", "_", label)


def equal_run(runs: Path, cfg: DictConfig, dataset_hash: str) -> Path | None:
    """A run directory in ``runs`` whose checkpoint trained what ``cfg`` trains, on the same data and for as
    long (another table's row under another label, e.g. table8's default-alpha row and table1's ``wldm``),
    if any. (A run that differs only in its length could be resumed, but then the row would
    train on in another row's directory.)"""
    from wldm.checkpoint import load_checkpoint
    from wldm.train import config_differences

    length = {k: cfg.get(k) for k in LENGTH_KEYS}
    for ckpt in sorted(runs.glob("*/last.pt")):
        state = load_checkpoint(ckpt)
        if state["dataset_hash"] != dataset_hash or {k: state["config"].get(k) for k in LENGTH_KEYS} != length:
            continue
        if not config_differences(state["config"], cfg):
            return ckpt.parent
    return None


def check_table(table: str, cfg: DictConfig) -> None:
    """Refuses a table that ``configs/reproduce.yaml`` (with its overrides) does not name."""
    if table not in cfg.tables:
        raise ValueError(f"unknown table {table!r}; available: {sorted(cfg.tables)}")


def table_dirs(table: str, cfg: DictConfig, quick: bool) -> tuple[Path, Path, str]:
    """``(table directory, runs directory, precision)`` of ``table`` under ``cfg``, after checking the three."""
    from wldm.train import PRECISIONS

    check_table(table, cfg)
    experiment = experiment_of(cfg.suite)  # (an unknown suite is refused by name)
    precision = str(cfg.get("precision", "fp32"))
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    tag = ("-quick" if quick else "") + ("" if precision == "fp32" else f"-{precision}")
    out = Path(cfg.out_dir) / f"{table}-{experiment}{tag}"  # e.g. table1-mw-quick, table1-kitchen
    # runs are shared by the tables of one suite and profile (table2 reuses table1's wldm);
    # resuming refuses a run directory that was trained with another config
    runs = Path(cfg.out_dir) / "runs" / (experiment + tag)
    return out, runs, precision


def table_eval_protocol(cfg: DictConfig, quick: bool) -> dict:
    """The evaluation settings of a table's rows: ``cfg.eval``, with the quick profile's on top (how the
    bin is picked is :func:`table_bins`'s)."""
    ev = OmegaConf.to_container(cfg.eval) | (OmegaConf.to_container(cfg.quick.eval) if quick else {})
    ev.pop("bins", None)
    if not isinstance(ev.get("combos", "test"), str):
        ev["combos"] = list(ev["combos"])
    return ev


def episode_budget(ev: dict, data) -> int:
    """The steps an evaluated episode may take: ``ev``'s ``max_episode_steps``, else the dataset's collection budget."""
    return int(ev.get("max_episode_steps") or data.meta["config"]["max_episode_steps"])


def row_eval_protocol(ev: dict, data, parts, *, suite: str, seed: int, label: str) -> tuple[dict, dict]:
    """``(settings, fixed)`` of one row's :func:`~wldm.eval.evaluate` call: the table's ``ev`` with the row's
    budget (default: its dataset's collection budget) and the videos it trained on (state or pixels), and
    what the row fixes besides (suite, video length, seed, label)."""
    ev = ev | {"max_episode_steps": episode_budget(ev, data), "frames": parts.config.frames}
    return ev, {"suite": suite, "video_frames": parts.config.video_frames, "seed": seed, "label": label}


BINS = {"sampled": True, "argmax": False}  # eval.bins -> the policy's ``sample``


def table_bins(cfg: DictConfig) -> tuple[str, ...]:
    """How a table's rows pick their action bin when evaluated (``cfg.eval.bins``), each evaluated in turn;
    the first is the table's headline."""
    bins = cfg.eval.get("bins", ["argmax"])
    bins = (bins,) if isinstance(bins, str) else tuple(str(b) for b in bins)
    if not bins or len(set(bins)) != len(bins) or any(b not in BINS for b in bins):
        raise ValueError(f"eval.bins must list distinct ways of picking the bin from {sorted(BINS)}, got {list(bins)}")
    return bins


def table_seeds(cfg: DictConfig) -> tuple[int, ...]:
    """The training seeds of every row: ``cfg.seeds`` (a list), or ``[cfg.seed]``."""
    seeds = cfg.get("seeds")
    seeds = [cfg.seed] if seeds is None else list(seeds)
    if not seeds or len(set(seeds)) != len(seeds) or not all(isinstance(x, int) and not isinstance(x, bool)
                                                             for x in seeds):
        raise ValueError(f"seeds must be a list of distinct integers, got {seeds!r}")
    return tuple(int(x) for x in seeds)


def seed_label(label: str, seed: int) -> str:
    """The label of a row's run with ``seed``: the row's own for seed 0 (so one-seed tables keep their runs),
    else ``"<label> seed<N>"``."""
    return label if seed == 0 else f"{label} seed{seed}"


def profile_name(quick: bool, precision: str) -> str:
    """``quick`` | ``full``, with the precision when it is not fp32 (``full-bf16``)."""
    return ("quick" if quick else "full") + ("" if precision == "fp32" else f"-{precision}")


def profile_train_overrides(cfg: DictConfig, quick: bool, precision: str) -> list[str]:
    """The training overrides every row of a table gets from its profile (``--quick``) and precision."""
    return (list(cfg.quick.train) if quick else []) + ([] if precision == "fp32" else [f"precision={precision}"])


def paired_dataset(path: str | Path, seed: int) -> Path:
    """The dataset that seed ``seed`` trains on under ``paired_data``: ``path`` itself for seed 0 (the
    default collection), else ``<path>-seed<seed>``, collected with ``wldm collect --seed <seed>``."""
    path = Path(str(path))
    return path if seed == 0 else path.with_name(f"{path.name}-seed{seed}")


def table_data_dir(cfg: DictConfig) -> Path:
    """The dataset of a table's rows that name none of their own: ``cfg.dataset``, or the suite's default."""
    return Path(cfg.dataset or suite_definition(cfg.suite).default_dataset)
