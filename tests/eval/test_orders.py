"""Per-order analyses of evaluated episodes (wldm.analyze.orders): first tasks, turns, prefixes, second choices."""

import numpy as np
import pytest
import torch


def test_by_first_task_groups_the_episodes_by_the_demanded_first_task():
    from wldm.analyze.orders import by_first_task

    episodes = [{"combo": "MBTH", "completed": "MB", "ordered": 2}, {"combo": "MKBS", "completed": "K", "ordered": 0},
                {"combo": "MKBS", "completed": "", "ordered": 0}, {"combo": "KBTH", "completed": "KBT", "ordered": 3}]
    assert by_first_task(episodes) == {"M": {"episodes": 3, "ordered": 2 / 3, "first_done": 1 / 3},
                                       "K": {"episodes": 1, "ordered": 3.0, "first_done": 1.0}}
    with pytest.raises(KeyError, match="'combo', 'completed' and 'ordered'"):
        by_first_task([{"combo": "MBTH", "completed": "M"}])


def test_by_task_in_order_counts_each_task_once_its_turn_has_come():
    from wldm.analyze.orders import by_task_in_order

    episodes = [{"combo": "MBTH", "completed": c} for c in ("MBTH", "MBT", "MK", "", "KM")]
    # M's turn comes in all 5 (done in 4: "KM" passes over the kettle, never demanded), B's in 4 (done in 2),
    # T's in 2 (2), H's in 2 (1); "MK" attempts B and never does it
    assert by_task_in_order(episodes) == {"M": {"attempts": 5, "done": 4, "rate": 0.8},
                                          "B": {"attempts": 4, "done": 2, "rate": 0.5},
                                          "T": {"attempts": 2, "done": 2, "rate": 1.0},
                                          "H": {"attempts": 2, "done": 1, "rate": 0.5}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        by_task_in_order([{"combo": "MBTH", "ordered": 1}])


def test_by_prefix_counts_each_step_of_an_order_and_splits_the_prefixes_no_training_order_begins_with():
    from wldm.analyze.orders import by_prefix, novel_prefixes, whole_orders

    episodes = [{"combo": "BDOW", "completed": c} for c in ("BDOW", "BDW", "BO", "", "DB")]
    episodes += [{"combo": "BODW", "completed": c} for c in ("BOD", "B")]
    prefixes = by_prefix(episodes)
    # an episode's step is attempted once the steps before it were done in order ("BO" attempts BD, fails it;
    # "DB" did D before its turn: it fails B)
    assert prefixes == {"B": {"attempts": 7, "done": 5, "rate": 5 / 7}, "BD": {"attempts": 3, "done": 2, "rate": 2 / 3},
                        "BDO": {"attempts": 2, "done": 1, "rate": 0.5}, "BDOW": {"attempts": 1, "done": 1, "rate": 1.0},
                        "BO": {"attempts": 2, "done": 1, "rate": 0.5}, "BOD": {"attempts": 1, "done": 1, "rate": 1.0},
                        "BODW": {"attempts": 1, "done": 0, "rate": 0.0}}
    # BODW is a training order: B, BO, BOD, BODW are seen; BD, BDO, BDOW begin none
    assert novel_prefixes(prefixes, ["BODW", "ODBW"]) == {"seen": {"attempts": 11, "done": 7, "rate": 7 / 11},
                                                          "novel": {"attempts": 6, "done": 4, "rate": 4 / 6}}
    assert novel_prefixes({}, ["BODW"])["novel"] == {"attempts": 0, "done": 0, "rate": None}
    # BDOW shown: done as demanded once, as the training order BODW once, as BWOD (no training order) once
    # (a task outside the demanded ones, as Kitchen records them, is no part of the order done)
    episodes += [{"combo": "BDOW", "completed": c} for c in ("BODW", "BWOD")] + [{"combo": "BODW", "completed": "BOKDW"}]
    assert whole_orders(episodes, ["BODW", "ODBW"]) == {
        "BDOW": {"episodes": 7, "complete": 3, "demanded": 1, "other_seen": 1},
        "BODW": {"episodes": 3, "complete": 1, "demanded": 1, "other_seen": 0}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        by_prefix([{"combo": "MBTH", "ordered": 1}])


@pytest.mark.parametrize("suite_name", ["metaworld", "kitchen"])
def test_the_tasks_done_in_turn_are_the_ordered_success_count_when_the_demanded_ones_came_in_order(suite_name):
    from wldm.analyze.orders import by_prefix, by_task_in_order, done_in_turn
    from wldm.envs.tasks import get_suite, ordered_success_count
    from wldm.eval.evaluate import completion_order

    suite = get_suite(suite_name)
    rng = np.random.default_rng(0)
    episodes, ordered, in_order = [], [], []
    for _ in range(400):
        demanded = rng.permutation(suite.n_tasks)[:4]
        demanded = demanded if suite.ordered else np.sort(demanded)  # Kitchen's combinations: canonical order
        # distinct completion steps (ties are ordered by task id, not by the demand), some tasks never done
        steps = np.where(rng.random(suite.n_tasks) < 0.7, rng.permutation(suite.n_tasks), -1)
        combo, completed = suite.format(demanded.tolist()), completion_order(torch.as_tensor(steps), suite)
        episodes.append({"combo": combo, "completed": completed})
        ordered.append(int(ordered_success_count(steps, demanded)))
        came_in_order = combo.startswith("".join(t for t in completed if t in combo))
        in_order.append(came_in_order)
        n = done_in_turn(combo, completed)
        assert n == ordered[-1] if came_in_order else n <= ordered[-1], (combo, completed, n, ordered[-1])
    assert 0 < sum(ordered) < 4 * len(episodes) and len(set(ordered)) == 5
    # both kinds occur, and on Kitchen some episodes in order did a task outside the demanded ones
    assert 0 < sum(in_order) < len(episodes)
    if suite_name == "kitchen":
        assert any(ok and any(t not in e["combo"] for t in e["completed"]) and o > 0
                   for e, ok, o in zip(episodes, in_order, ordered))
    in_turn = [done_in_turn(e["combo"], e["completed"]) for e in episodes]
    assert sum(t["done"] for t in by_task_in_order(episodes).values()) == sum(in_turn)
    assert sum(t["done"] for t in by_prefix(episodes).values()) == sum(in_turn)
    # a step is attempted by every episode that did the ones before it in turn, and by none that did not
    assert sum(t["attempts"] for t in by_prefix(episodes).values()) == sum(min(n + 1, 4) for n in in_turn)


def test_missed_turns_say_whether_the_policy_chose_another_task_or_completed_nothing_more():
    from wldm.analyze.orders import missed_turns

    done = ("MBTH", "MK", "MT", "M", "", "KM", "MKB", "MBKT", "HM")
    episodes = [{"combo": "MBTH", "completed": c} for c in done]
    # B missed 4 times: "MK" went on with the kettle (never demanded), "MT" with T out of its turn, "M" and "KM"
    # with nothing; M missed by "" (nothing) and "HM" (H before its turn); T by "MKB", H by "MBKT"
    assert missed_turns(episodes) == {
        "B": {"missed": 4, "other_demanded": 1, "outside": 1, "nothing": 2},
        "M": {"missed": 2, "other_demanded": 1, "outside": 0, "nothing": 1},
        "T": {"missed": 1, "other_demanded": 0, "outside": 0, "nothing": 1},
        "H": {"missed": 1, "other_demanded": 0, "outside": 0, "nothing": 1}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        missed_turns([{"combo": "MBTH", "ordered": 1}])


def test_second_task_choices_splits_the_episodes_that_did_the_first_task_by_what_came_next():
    from wldm.analyze.orders import second_task_choices

    episodes = [{"combo": "MBTH", "completed": c} for c in ("MK", "MKB", "MB", "M", "", "KM", "MS")]
    choices = second_task_choices(episodes)
    assert choices == {"episodes": 7, "first_done": 5, "right_second": 1, "other_second": 3, "nothing_more": 1,
                       "pairs": {"MB -> MK": 2, "MB -> MB": 1, "MB -> MS": 1}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        second_task_choices([{"combo": "MBTH", "ordered": 1}])


def test_first_completion_position_says_which_of_the_demanded_tasks_an_episode_did_first():
    from wldm.analyze.orders import first_completion_position

    episodes = [{"combo": "BDOW", "completed": c} for c in ("DOW", "D", "BD", "", "WB")]
    episodes += [{"combo": "ODWB", "completed": c} for c in ("ODWB", "O")]
    assert first_completion_position(episodes) == {
        "B": {"1": 0.2, "2": 0.4, "3": 0.0, "4": 0.2, "none": 0.2, "episodes": 5},
        "O": {"1": 1.0, "2": 0.0, "3": 0.0, "4": 0.0, "none": 0.0, "episodes": 2}}
    with pytest.raises(KeyError, match="an episode needs 'combo' and 'completed'"):
        first_completion_position([{"combo": "MBTH", "ordered": 1}])
