"""The suite registry: everything the rest of wldm asks a suite for, in one registered object.

A suite is a task set (:class:`~wldm.envs.tasks.Suite`: letters, combinations, held-out split, the order
metric), a scene (a :class:`~wldm.envs.multitask.MultiTaskEnv` subclass), a scripted expert (a
:class:`~wldm.envs.scripted.ScriptedExpertPolicy` subclass with its ``config_class``), and the numbers that
collection, the expert check, training configs and evaluation read. wldm's own two are registered in
:mod:`wldm.envs.suites`; a user's registers the same way, from their own module (README "Add a suite")::

    register_suite(SuiteDefinition(tasks=MY_TASKS, scene=MyScene, expert=MyExpertPolicy, ...))

Scene and expert may be given as ``"module:attribute"`` strings (gymnasium's entry points), imported
when first used, so that naming a suite imports no simulator.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from wldm.envs.tasks import Suite

DEFAULT_SUITE = "metaworld"  # what commands run when no --suite is given


def resolve_entry_point(target: str | Any) -> Any:
    """``"package.module:Attribute"`` imported and looked up; anything else returned as it is."""
    if not isinstance(target, str):
        return target
    module, sep, attribute = target.partition(":")
    if not sep:
        raise ValueError(f"an entry point is 'module:attribute', got {target!r}")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class SuiteDefinition:
    """One suite: what its scene, expert, collection, check and configs are.

    Args:
        tasks: the task set, its combinations and splits (its ``name`` is the suite's name).
        scene: the gymnasium scene class (or ``"module:Class"``), constructed as
            ``scene(tasks=..., max_episode_steps=..., width=..., height=..., episode_plan=...)`` plus
            ``camera`` (when not ``None``) and any scene-specific keyword of :func:`~wldm.envs.make_env`
            (Meta-World's ``layout``).
        expert: the scripted expert, a :class:`~wldm.envs.scripted.ScriptedExpertPolicy` subclass (or
            ``"module:Class"``) whose ``config_class`` is its settings' dataclass.
        max_episode_steps: the episode budget of collection, evaluation and the floor.
        demos_per_combo: demonstrations per combination that ``wldm collect`` keeps.
        max_passes: rounds of replacement episodes for rejected demonstrations.
        camera: the render camera of videos and pixels (``None``: the scene's own view).
        required: the expert check's share of all episodes that must complete every task in order.
        required_per_combo: the same share within each combination.
        experiment: the training config ``configs/experiment/<experiment>.yaml`` (searched in the user's
            ``--config-dir`` too); also the default dataset ``data/<experiment>`` and the name of its tables'
            folders (``table1-<experiment>``).
        display_name: how tables and the front page name it.
    """

    tasks: Suite
    scene: str | type
    expert: str | type
    max_episode_steps: int
    demos_per_combo: int
    experiment: str
    max_passes: int = 4
    camera: str | None = None
    required: float = 0.9
    required_per_combo: float = 0.8
    display_name: str | None = None

    @property
    def name(self) -> str:
        return self.tasks.name

    @property
    def title(self) -> str:
        """The name tables show (``display_name``, else ``name``)."""
        return self.display_name or self.name

    @property
    def default_dataset(self) -> str:
        """Where ``wldm collect`` writes and commands read this suite's data unless told otherwise."""
        return f"data/{self.experiment}"

    def scene_class(self) -> type:
        return resolve_entry_point(self.scene)

    def expert_class(self) -> type:
        return resolve_entry_point(self.expert)

    def __post_init__(self) -> None:
        for field in ("max_episode_steps", "demos_per_combo", "max_passes"):
            if int(getattr(self, field)) <= 0:
                raise ValueError(f"suite {self.name!r}: {field} must be positive, got {getattr(self, field)}")
        for field in ("required", "required_per_combo"):
            if not 0.0 <= float(getattr(self, field)) <= 1.0:
                raise ValueError(f"suite {self.name!r}: {field} is a share in [0, 1], got {getattr(self, field)}")


SUITE_DEFINITIONS: dict[str, SuiteDefinition] = {}  # name -> definition (wldm's own: metaworld, kitchen)


def register_suite(definition: SuiteDefinition) -> SuiteDefinition:
    """Register ``definition`` under its task set's name; registering an equal definition again is a no-op
    (a module imported twice), another one under a taken name is an error."""
    if not isinstance(definition, SuiteDefinition):
        raise TypeError(f"register_suite takes a SuiteDefinition, got {type(definition).__name__}")
    known = SUITE_DEFINITIONS.get(definition.name)
    if known is not None and known != definition:
        raise ValueError(f"suite {definition.name!r} is already registered (scene {known.scene!r})")
    SUITE_DEFINITIONS[definition.name] = definition
    return definition


def unregister_suite(name: str) -> None:
    """Remove a registered suite (tests, notebooks)."""
    SUITE_DEFINITIONS.pop(name, None)


def suite_definition(suite: str | SuiteDefinition) -> SuiteDefinition:
    """The definition of the suite named ``suite`` (a definition is returned as it is)."""
    if isinstance(suite, SuiteDefinition):
        return suite
    import wldm.envs.suites  # noqa: F401  (registers wldm's own)

    try:
        return SUITE_DEFINITIONS[suite]
    except KeyError:
        raise ValueError(f"unknown suite {suite!r}; expected one of {sorted(SUITE_DEFINITIONS)} (a suite of your "
                         f"own is registered by its module: imports=[my_pkg.my_suite])") from None


def registered_suites() -> dict[str, SuiteDefinition]:
    """Every registered suite by name, wldm's own first."""
    import wldm.envs.suites  # noqa: F401

    return dict(SUITE_DEFINITIONS)
