import numpy as np
import pytest

from wldm.envs.tasks import KITCHEN, METAWORLD, get_suite, ordered_success_count, set_success_count


def test_metaworld_split_is_17_train_7_test_without_overlap():
    all_combos = METAWORLD.all_combos()
    assert len(all_combos) == 24 and len(set(all_combos)) == 24
    train, test = METAWORLD.train_combos(), METAWORLD.test_combos
    assert len(train) == 17 and len(test) == 7
    assert not set(train) & set(test)
    assert set(train) | set(test) == set(all_combos)


def test_kitchen_split_is_17_fixed_train_and_7_test_in_canonical_order():
    train, test = KITCHEN.train_combos(), KITCHEN.test_combos
    assert len(train) == 17 and len(test) == 7 and not set(train) & set(test)
    assert len(KITCHEN.all_combos()) == 35 and len(KITCHEN.dataset_combos()) == 24
    for combo in train + test:
        assert KITCHEN.parse(combo)  # canonical order, valid letters
    assert METAWORLD.dataset_combos() == METAWORLD.all_combos()


# The folders of Gupta et al.'s kitchen_demos_multitask (the human demonstrations the paper distils),
# one per task set and order; postcorl_microwave_bottomknob_switch_slide repeats a friday set.
RELAY_FOLDERS = (
    "friday_kettle_bottomknob_hinge_slide", "friday_kettle_bottomknob_switch_slide", "friday_kettle_switch_hinge_slide",
    "friday_kettle_topknob_bottomknob_slide", "friday_kettle_topknob_switch_slide",
    "friday_microwave_bottomknob_hinge_slide", "friday_microwave_bottomknob_switch_slide",
    "friday_microwave_kettle_bottomknob_hinge", "friday_microwave_kettle_bottomknob_slide",
    "friday_microwave_kettle_hinge_slide", "friday_microwave_kettle_switch_slide",
    "friday_microwave_kettle_topknob_hinge", "friday_microwave_kettle_topknob_switch",
    "friday_microwave_topknob_bottomknob_hinge", "friday_microwave_topknob_bottomknob_slide",
    "friday_topknob_bottomknob_hinge_slide", "friday_topknob_bottomknob_switch_slide",
    "postcorl_kettle_bottomknob_switch_hinge", "postcorl_kettle_topknob_bottomknob_hinge",
    "postcorl_kettle_topknob_bottomknob_switch", "postcorl_microwave_bottomknob_switch_slide",
    "postcorl_microwave_kettle_switch_hinge", "postcorl_microwave_switch_hinge_slide",
    "postcorl_microwave_topknob_bottomknob_switch", "postcorl_microwave_topknob_switch_hinge",
)
RELAY_NAMES = {"microwave": "M", "kettle": "K", "bottomknob": "B", "topknob": "T", "switch": "L", "slide": "S",
               "hinge": "H"}


def test_kitchen_combinations_are_the_task_sets_of_the_human_demonstrations():
    sets = {"".join(sorted((RELAY_NAMES[w] for w in f.split("_")[1:]), key=KITCHEN.letters.index))
            for f in RELAY_FOLDERS}
    assert len(sets) == 24 and set(KITCHEN.dataset_combos()) == sets
    assert set(KITCHEN.train_combos()) == sets - set(KITCHEN.test_combos)
    # every first task of a held-out order starts training orders too
    assert {c[0] for c in KITCHEN.test_combos} <= {c[0] for c in KITCHEN.train_combos()}


@pytest.mark.parametrize(
    "combo, message",
    [("DOBX", "unknown task letter"), ("DOBD", "repeats"), ("DOB", "has 3 tasks"), ("MKBT", "unknown")],
)
def test_bad_metaworld_combos_raise(combo, message):
    with pytest.raises(ValueError, match=message):
        METAWORLD.parse(combo)


def test_kitchen_rejects_non_canonical_order():
    with pytest.raises(ValueError, match="canonical order"):
        KITCHEN.parse("KMBT")


def test_unknown_suite():
    with pytest.raises(ValueError, match="unknown suite"):
        get_suite("atari")


def test_parse_and_format_round_trip():
    assert METAWORLD.parse("ODWB") == (1, 0, 3, 2)
    assert METAWORLD.format((1, 0, 3, 2)) == "ODWB"


def test_ordered_success_count_walks_events_in_time():
    demo = np.array([0, 1, 2, 3])  # D O B W
    # completed D@10, O@20, B@30, W@40 -> 4
    assert ordered_success_count(np.array([10, 20, 30, 40]), demo) == 4
    # O done before D: D counts, O was missed, so the pointer stops at 1
    assert ordered_success_count(np.array([20, 10, 30, 40]), demo) == 1
    # D, O done, B never: 2 even though W was done later
    assert ordered_success_count(np.array([10, 20, -1, 40]), demo) == 2
    # nothing done
    assert ordered_success_count(np.array([-1, -1, -1, -1]), demo) == 0
    # same-step completions count in demo order
    assert ordered_success_count(np.array([5, 5, 6, 6]), demo) == 4
    # batched
    steps = np.array([[10, 20, 30, 40], [20, 10, 30, 40]])
    assert ordered_success_count(steps, np.stack([demo, demo])).tolist() == [4, 1]


def test_set_count_ignores_order():
    demo = np.array([1, 0, 3, 2])
    assert set_success_count(np.array([True, True, False, True]), demo) == 3


def test_torch_success_counts_match_the_numpy_metric():
    import torch

    from wldm.envs.transforms import success_counts

    rng = np.random.default_rng(0)
    steps = rng.integers(-1, 6, size=(500, 4))
    demo = np.stack([rng.permutation(4) for _ in range(500)])
    completed = steps >= 0
    ordered, sets = success_counts(torch.as_tensor(steps), torch.as_tensor(completed), torch.as_tensor(demo))
    assert ordered.tolist() == ordered_success_count(steps, demo).tolist()
    assert sets.tolist() == set_success_count(completed, demo).tolist()
