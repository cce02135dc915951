"""wldm's own suites, registered as a user's would be (:func:`wldm.envs.registry.register_suite`)."""

from __future__ import annotations

from wldm.envs.registry import SuiteDefinition, register_suite
from wldm.envs.tasks import KITCHEN, METAWORLD

METAWORLD_SUITE = register_suite(SuiteDefinition(
    tasks=METAWORLD,
    scene="wldm.envs.metaworld_multi:MetaWorldMultiEnv",
    expert="wldm.envs.metaworld_expert:MetaWorldExpertPolicy",
    max_episode_steps=1000,  # the expert needs 481 steps on average, p95 602, max 834
    demos_per_combo=20,  # the paper's
    max_passes=4,
    camera="wldm_front",
    required=0.97,
    required_per_combo=0.9,
    experiment="mw",
    display_name="Meta-World",
))

KITCHEN_SUITE = register_suite(SuiteDefinition(
    tasks=KITCHEN,
    scene="wldm.envs.kitchen_multi:KitchenMultiEnv",
    expert="wldm.envs.kitchen_expert:KitchenExpertPolicy",
    max_episode_steps=500,  # the expert needs 378 on average, p95 428 (FrankaKitchen-v1 gives 280)
    demos_per_combo=24,  # ~566 over 24 combinations, as the paper's
    max_passes=10,  # some chains succeed ~60% of the time
    camera=None,
    required=0.90,
    required_per_combo=0.7,
    experiment="kitchen",
    display_name="Franka Kitchen",
))
