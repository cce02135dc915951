"""Loading the project's composable configs (``configs/``) with Hydra's compose API, and the user's
modules and config folders that extend them (a trunk registered from outside wldm, its method YAML)."""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

from omegaconf import DictConfig

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
CONFIG_PATH_ENV = "WLDM_CONFIG_PATH"  # more config folders, searched before configs/ (os.pathsep between them)


def config_dirs() -> list[Path]:
    """The user's config folders (``--config-dir``, or ``$WLDM_CONFIG_PATH``), in search order."""
    return [Path(d).resolve() for d in os.environ.get(CONFIG_PATH_ENV, "").split(os.pathsep) if d]


def add_config_dir(path: str | Path) -> None:
    """Search ``path`` for configs (e.g. ``method/my_backbone.yaml``) before the user's other folders and
    ``configs/``; through the environment, so worker processes (``reproduce --jobs``) search it too."""
    path = Path(path).resolve()
    if not path.is_dir():
        raise FileNotFoundError(f"--config-dir {path}: no such folder")
    os.environ[CONFIG_PATH_ENV] = os.pathsep.join(str(d) for d in [path, *(d for d in config_dirs() if d != path)])


def load_config(name: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose ``configs/<name>.yaml`` with Hydra-style ``key=value`` overrides; groups (``method=...``)
    are also looked up in the user's config folders (:func:`config_dirs`)."""
    from hydra import compose, initialize_config_dir

    if not (CONFIG_DIR / f"{name}.yaml").is_file():
        raise FileNotFoundError(f"no config {name!r} in {CONFIG_DIR}")
    extra = config_dirs()
    search = [f"hydra.searchpath=[{','.join(f'file://{d}' for d in extra)}]"] if extra else []
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        return compose(config_name=name, overrides=[*search, *list(overrides or [])])


def import_modules(names) -> None:
    """Import the user's modules (a config's ``imports``) before anything is built: the trunks they register
    become backbones. The working directory is searched last, as ``python -m`` would."""
    if not names:
        return
    if isinstance(names, str):
        names = [names]
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    for name in names:
        try:
            importlib.import_module(str(name))
        except ModuleNotFoundError as e:
            raise ModuleNotFoundError(f"imports: cannot import {name!r} ({e}); is its folder on PYTHONPATH or "
                                      f"the working directory?") from e
