"""Loading the project's composable configs (``configs/``) with Hydra's compose API, and the user's
modules and config folders that extend them (a trunk registered from outside wldm, its method YAML)."""

from __future__ import annotations

import difflib
import importlib
import os
import re
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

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


# Subtrees of a config whose keys are not all in its YAML: another component checks them by name.
OPEN_KEYS = {
    "train": ("method",),  # the method's loss refuses a key it does not take (wldm.methods.build_loss)
    "eval": (),
    "quickstart": (),
    "collect": ("expert",),  # the suite's expert settings (wldm.envs.expert_config refuses unknown ones)
    "reproduce": ("tables", "floor.settings"),  # a user's own table: +tables.mine=[vbet,my_backbone]; wldm floor's
                                                # settings (FloorConfig refuses unknown ones)
}


class UnknownConfigKeyError(ValueError):
    """An override names a key that no config defines (a typo, or one appended with ``+``)."""


def _group_names() -> set[str]:
    """The config groups (``method``, ``experiment``, ...) of ``configs/`` and the user's folders."""
    return {d.name for root in [CONFIG_DIR, *config_dirs()] if root.is_dir() for d in root.iterdir() if d.is_dir()}


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("~+")


def _leaf_keys(node, prefix: str = "") -> list[str]:
    if isinstance(node, dict):
        if not node and prefix:
            return [prefix]
        return [k for key, value in node.items() for k in _leaf_keys(value, f"{prefix}.{key}" if prefix else str(key))]
    return [prefix]


def _unknown_key_error(name: str, unknown: list[str], base: DictConfig) -> UnknownConfigKeyError:
    known = set(_leaf_keys(OmegaConf.to_container(base, resolve=False)))
    prefixes = {".".join(k.split(".")[:i]) for k in known for i in range(1, k.count(".") + 1)}
    details = []
    for key in unknown:
        near = difflib.get_close_matches(key, sorted(known | prefixes), n=1, cutoff=0.5)
        details.append(f"{key!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
    return UnknownConfigKeyError(f"unknown key(s) of configs/{name}.yaml: {', '.join(details)}; "
                                 f"see configs/{name}.yaml for the valid keys")


def check_known_keys(name: str, cfg: DictConfig, base: DictConfig) -> None:
    """Refuse keys of ``cfg`` that ``base`` (the same config composed with the same groups and no key
    overrides) does not define, outside :data:`OPEN_KEYS`, naming the nearest valid key."""
    known = set(_leaf_keys(OmegaConf.to_container(base, resolve=False)))
    prefixes = {".".join(k.split(".")[:i]) for k in known for i in range(1, k.count(".") + 1)}
    open_keys = OPEN_KEYS.get(name, ())
    unknown = [k for k in _leaf_keys(OmegaConf.to_container(cfg, resolve=False))
               if k not in known and k not in prefixes and not any(k == o or k.startswith(o + ".") for o in open_keys)]
    if unknown:
        raise _unknown_key_error(name, unknown, base)


def load_config(name: str, overrides: list[str] | None = None, *, check_keys: bool = True) -> DictConfig:
    """Compose ``configs/<name>.yaml`` with Hydra-style ``key=value`` overrides; groups (``method=...``)
    are also looked up in the user's config folders (:func:`config_dirs`).

    A key that no config defines, appended with ``+`` or not, is refused by name with the nearest
    valid one (:func:`check_known_keys`; ``check_keys=False`` skips that)."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException

    if not (CONFIG_DIR / f"{name}.yaml").is_file():
        raise FileNotFoundError(f"no config {name!r} in {CONFIG_DIR}")
    extra = config_dirs()
    search = [f"hydra.searchpath=[{','.join(f'file://{d}' for d in extra)}]"] if extra else []
    overrides = list(overrides or [])
    groups = _group_names()
    choices = [o for o in overrides if _override_key(o) in groups and not o.startswith("~")]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        try:
            cfg = compose(config_name=name, overrides=[*search, *overrides])
        except ConfigCompositionException as e:
            missing = re.match(r"Could not override '([^']+)'", str(e))
            if not (check_keys and missing):
                raise
            # (Hydra's own hint is to append the key with +, which would then be silently ignored)
            raise _unknown_key_error(name, [missing.group(1)],
                                     compose(config_name=name, overrides=[*search, *choices])) from None
        if check_keys:
            check_known_keys(name, cfg, compose(config_name=name, overrides=[*search, *choices]))
    return cfg


def import_modules(names) -> None:
    """Import the user's modules (a config's ``imports``) before anything is built: the trunks they register
    become backbones. They are found as any import is, among installed packages and ``PYTHONPATH``; no
    folder is added to ``sys.path`` here."""
    if not names:
        return
    if isinstance(names, str):
        names = [names]
    for name in names:
        try:
            importlib.import_module(str(name))
        except ModuleNotFoundError as e:
            raise ModuleNotFoundError(f"imports: cannot import {name!r} ({e}); install its package or put its "
                                      f"folder on PYTHONPATH (e.g. PYTHONPATH=. wldm ...)") from e
