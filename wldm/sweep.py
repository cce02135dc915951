"""``wldm train -m key=a,b ...``: a sweep of training runs through Hydra's multirun and its launchers.

``wldm`` is a command with subcommands, and Hydra's ``@hydra.main`` parses a whole command line of its
own. So ``wldm train`` composes its config with Hydra's compose API for one run, and hands a command
line with ``-m`` (``--multirun``) to a ``@hydra.main`` app over the same ``configs/train.yaml``. Each
job of the sweep is then one :func:`wldm.train.train`, launched by whatever ``hydra/launcher`` says
(Hydra's basic launcher by default), in its own run directory under the sweep directory, named by
the overrides swept: ``multirun/train/<date>/<time>/method=vbet,seed=1``.
"""

from __future__ import annotations

import itertools
import sys

from wldm.config import CONFIG_DIR, config_dirs, load_config

SWEEP_DIR = "multirun/train/${now:%Y-%m-%d}/${now:%H-%M-%S}"  # hydra.sweep.dir, unless the command sets it


def _parse(overrides: list[str]):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create().parse_overrides(overrides)


def sweep_jobs(overrides: list[str]) -> list[list[str]]:
    """The overrides of each job a multirun of ``overrides`` launches (the basic sweeper's cross product),
    ``hydra.*`` overrides left out."""
    fixed, swept = [], []
    for o in _parse(overrides):
        if o.key_or_group.startswith("hydra"):
            continue
        text = o.input_line
        if o.is_sweep_override():
            key = text.split("=", 1)[0]
            swept.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            fixed.append(text)
    return [[*fixed, *combo] for combo in itertools.product(*swept)] if swept else [fixed]


def multirun_train(overrides: list[str]) -> int:
    """Launch the training runs of the sweep ``overrides`` (``-m`` already removed) through Hydra's multirun.

    Every job's config is checked first, as ``wldm train`` checks one (unknown keys, counts, the dataset),
    so that a typo stops the sweep before any job starts. A job's ``out_dir`` is its Hydra output
    directory unless the command sets ``out_dir``."""
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig, OmegaConf

    from wldm.train import check_train_config, train

    jobs = sweep_jobs(overrides)
    for job in jobs:  # before anything is launched
        check_train_config(load_config("train", job))
    parsed = [o for o in _parse(overrides) if not o.key_or_group.startswith("hydra")]
    swept = [o.key_or_group.lstrip("+~") for o in parsed if o.is_sweep_override()]
    fixed = [o.key_or_group.lstrip("+~") for o in parsed if not o.is_sweep_override()]
    sets_out_dir = "out_dir" in fixed + swept
    given = {o.split("=", 1)[0] for o in overrides}
    hydra_args = [f"hydra.sweep.dir={SWEEP_DIR}"] if "hydra.sweep.dir" not in given else []
    if "hydra.sweep.subdir" not in given:
        hydra_args.append("hydra.sweep.subdir=${hydra.job.override_dirname}")
    if fixed and "hydra.job.config.override_dirname.exclude_keys" not in given:
        hydra_args.append(f"hydra.job.config.override_dirname.exclude_keys=[{','.join(fixed)}]")
    extra = config_dirs()
    if extra:
        hydra_args.append(f"hydra.searchpath=[{','.join(f'file://{d}' for d in extra)}]")

    @hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base=None)
    def job(cfg: DictConfig) -> str:
        if not sets_out_dir:
            OmegaConf.set_struct(cfg, False)
            cfg.out_dir = HydraConfig.get().runtime.output_dir
        return str(train(cfg))

    argv = sys.argv
    sys.argv = ["wldm train", "--multirun", *overrides, *hydra_args]
    try:
        job()
    finally:
        sys.argv = argv
    print(f"{len(jobs)} training run(s) launched: " + "; ".join(" ".join(j[len(fixed):]) or "(no sweep)" for j in jobs))
    return 0
