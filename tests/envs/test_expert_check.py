"""The scripted experts' acceptance check on a fixed subset, in CI: every Meta-World order and the seven
held-out Kitchen combinations, one seed each (``make check`` / ``check-kitchen`` run all of them x 10)."""

import pytest

from wldm.envs.check import CheckResult, check_suite, main
from wldm.envs.tasks import get_suite


@pytest.mark.parametrize("suite, combos", [
    ("metaworld", list(get_suite("metaworld").all_combos())),  # all 24 orders
    ("kitchen", list(get_suite("kitchen").test_combos)),  # 7 of the 35 combinations
])
def test_expert_completes_every_combination_of_the_ci_subset(suite, combos):
    check = check_suite(suite, episodes=1, combos=combos, render_episodes=0, image_size=32)
    assert sorted(check.completed) == sorted(combos)
    failed = {c: ok_n for c, ok_n in check.completed.items() if ok_n != (1, 1)}
    assert not failed, f"{suite}: the expert did not complete every task in order on {failed}"
    assert check.passed


def test_check_fails_a_combination_below_its_minimum_even_when_the_total_passes(capsys):
    good = {f"C{i}": (10, 10) for i in range(20)}
    assert CheckResult(good, required=0.9, required_per_combo=0.7).passed
    one_bad = good | {"C0": (6, 10)}  # 196/200 = 98% in all, but C0 at 60%
    check = CheckResult(one_bad, required=0.9, required_per_combo=0.7)
    assert check.rate == pytest.approx(0.98) and check.failing_combos == ["C0"] and not check.passed
    assert not CheckResult(good | {"C0": (7, 10)}, required=0.99, required_per_combo=0.7).passed  # the total
    # the command says which combination failed, and exits non-zero: an episode budget too short for any order
    assert main(["metaworld", "--episodes", "1", "--combos", "ODWB", "--render-episodes", "0",
                 "--max-steps", "50"]) == 1
    assert "FAIL: ODWB completed 0/1; required 90% of each combination's" in capsys.readouterr().out
