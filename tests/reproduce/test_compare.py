"""`wldm results compare`: a rerun reproduces a committed table only when every shared (row, seed) is identical."""

import copy
import json
import math
from pathlib import Path

import pytest

from wldm.cli import main
from wldm.reproduce.compare import compare_tables
from wldm.reproduce.merge import MergeConflict

COMMITTED = Path(__file__).resolve().parents[2] / "results" / "metaworld" / "table1.json"


@pytest.fixture
def committed() -> dict:
    return json.loads(COMMITTED.read_text())


def write(path: Path, table: dict) -> str:
    path.write_text(json.dumps(table))
    return str(path)


def test_a_table_reproduces_itself_and_a_rerun_of_one_row_is_compared_on_that_row_alone(committed, tmp_path, capsys):
    rerun = copy.deepcopy(committed)
    rerun["commit"] = "0" * 40  # another commit's rerun: its code stamp is not a value
    wldm = rerun["rows"]["wldm"]
    keep = wldm["seeds"].index(2)
    for key, values in list(wldm.items()):
        if isinstance(values, list) and len(values) == len(committed["rows"]["wldm"]["seeds"]):
            wldm[key] = [values[keep]]
    for values in wldm["by_bins"].values():
        for key in values:
            values[key] = [values[key][keep]]
    wldm["runs"] = ["another_folder"]
    rerun["rows"] = {"wldm": wldm}
    assert main(["results", "compare", write(tmp_path / "rerun.json", rerun), "--against", str(COMMITTED)]) == 0
    out = capsys.readouterr().out
    assert "wldm seed 2: identical (held out 2.27, training 3.02, data e39c67c8)" in out
    assert "1 of 1 (row, seed) reproduced exactly" in out


def test_one_ulp_or_other_data_is_named_and_fails(committed, tmp_path, capsys):
    rerun = copy.deepcopy(committed)
    score = rerun["rows"]["vbet"]["heldout_ordered"][1]
    rerun["rows"]["vbet"]["heldout_ordered"][1] = math.nextafter(score, math.inf)
    rerun["rows"]["wldm"]["dataset_hashes"][0] = "f" * 64
    assert main(["results", "compare", write(tmp_path / "rerun.json", rerun), "--against", str(COMMITTED)]) == 1
    out = capsys.readouterr().out
    assert f"vbet seed 1: DIFFERS (heldout_ordered {math.nextafter(score, math.inf)!r} here, {score!r} committed)" in out
    assert "wldm seed 0: DIFFERS (dataset_hashes 'ffff" in out
    shared = sum(len(row["seeds"]) for row in committed["rows"].values())
    assert "vbet seed 0: identical" in out and f"{shared - 2} of {shared} (row, seed) reproduced exactly" in out


def test_other_tables_protocols_or_no_shared_seed_are_refused(committed):
    other_suite = dict(copy.deepcopy(committed), suite="kitchen")
    with pytest.raises(MergeConflict, match="not the same table: suite 'kitchen' against 'metaworld'"):
        compare_tables(other_suite, committed)
    other_protocol = copy.deepcopy(committed)
    other_protocol["protocol"]["eval"]["runs_per_video"] = 1
    with pytest.raises(MergeConflict, match=r"other protocols: \['eval'\]"):
        compare_tables(other_protocol, committed)
    unshared = copy.deepcopy(committed)
    unshared["rows"] = {"a row it lacks": dict(committed["rows"]["wldm"])}
    with pytest.raises(MergeConflict, match="share no \\(row, seed\\)"):
        compare_tables(unshared, committed)


def test_a_difference_made_on_another_cpu_kind_says_so(committed, tmp_path, capsys):
    """The committed WL-DM seed 0 was trained on an AVX2 EPYC; a rerun on an AVX-512 one differs and is told why.
    A difference on the same kind gets no such line."""
    rerun = copy.deepcopy(committed)
    rerun.pop("sources")
    rerun["machine"] = "AMD EPYC (family 26 model 2, avx512f avx512_bf16), 2 cores available, 1 torch thread(s)"
    rerun["rows"]["wldm"]["heldout_ordered"][0] += 0.02
    score = rerun["rows"]["vbet"]["heldout_ordered"][2]
    rerun["rows"]["vbet"]["heldout_ordered"][2] = math.nextafter(score, math.inf)  # trained on that very kind
    assert main(["results", "compare", write(tmp_path / "rerun.json", rerun), "--against", str(COMMITTED)]) == 1
    lines = capsys.readouterr().out.splitlines()
    wldm = next(line for line in lines if line.startswith("wldm seed 0:"))
    assert wldm.endswith("; made on another CPU kind: AMD EPYC (family 26 model 2, avx512f avx512_bf16) here, "
                         "AMD EPYC (family 25 model 1, avx2) committed")
    vbet = next(line for line in lines if line.startswith("vbet seed 2:"))
    assert "DIFFERS" in vbet and "CPU kind" not in vbet
    assert lines[-1].startswith("Training rounds differently on another CPU kind")


def trained_otherwise(committed: dict, shifts: dict[int, float], machine: str | None = None) -> dict:
    """The committed table as if WL-DM's seeds ``shifts`` had trained in bf16, each held-out Avg moved by its shift
    (the training orders by half of it); every other row left out."""
    table = copy.deepcopy(committed)
    table["profile"] = "quick-bf16"
    table["protocol"]["train_overrides"] = [*table["protocol"]["train_overrides"], "precision=bf16", "checkpoint_every=1000"]
    if machine:
        table.pop("sources")
        table["machine"] = machine
    wldm = table["rows"]["wldm"]
    keep = [wldm["seeds"].index(s) for s in shifts]
    argmax = wldm["by_bins"]["argmax"]
    for key in ("heldout_ordered", "train_ordered"):
        half = 1.0 if key == "heldout_ordered" else 0.5
        argmax[key] = [argmax[key][i] + half * shift for i, shift in zip(keep, shifts.values())]
    wldm["seeds"] = list(shifts)
    table["rows"] = {"wldm": wldm}
    return table


def test_a_table_trained_otherwise_is_told_its_paired_difference_and_whether_it_is_beyond_the_noise(
        committed, tmp_path, capsys):
    """``wldm results difference``: per seed, table − reference; the t interval over 3 seeds by hand
    (mean 0.30, sd 0.20, t(2) = 4.303: half-width 0.497); a tight shift is beyond the noise."""
    spread = write(tmp_path / "spread.json", trained_otherwise(committed, {0: 0.1, 1: 0.3, 2: 0.5}))
    assert main(["results", "difference", spread, "--against", str(COMMITTED)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("ordered success under argmax bins (trained with precision=bf16 against nothing more):")
    assert lines[1] == "wldm held out: +0.10, +0.30, +0.50 (seeds 0, 1, 2) -> +0.30 [-0.20, +0.80], inside the noise"
    assert lines[2] == "wldm training orders: +0.05, +0.15, +0.25 (seeds 0, 1, 2) -> +0.15 [-0.10, +0.40], inside the noise"
    assert len(lines) == 3  # V-BET, V-DT, VIMA: not in the table, not compared
    tight = write(tmp_path / "tight.json", trained_otherwise(committed, {1: 0.30, 3: 0.31, 4: 0.29}))
    main(["results", "difference", tight, "--against", str(COMMITTED)])
    assert "-> +0.30 [+0.28, +0.32], beyond the noise" in capsys.readouterr().out
    one = write(tmp_path / "one.json", trained_otherwise(committed, {2: -0.4}))
    main(["results", "difference", one, "--against", str(COMMITTED)])
    assert "wldm held out: -0.40 (seeds 2) -> -0.40 (one seed: no interval)" in capsys.readouterr().out


def test_a_paired_difference_names_the_seeds_made_on_other_cpu_kinds_and_refuses_another_evaluation(
        committed, tmp_path, capsys):
    """The committed WL-DM seeds 0-2 were made on an AVX2 EPYC, seeds 3-4 on an AVX-512 one."""
    from wldm.reproduce.compare import paired_differences

    zen5 = "AMD EPYC (family 26 model 2, avx512f avx512_bf16), 2 cores available, 1 torch thread(s)"
    table = trained_otherwise(committed, {0: 0.1, 3: 0.2, 4: 0.3}, machine=zen5)
    main(["results", "difference", write(tmp_path / "t.json", table), "--against", str(COMMITTED)])
    assert capsys.readouterr().out.splitlines()[1].endswith("inside the noise; seeds 0 made on other CPU kinds")
    # a second reference holding seed 0 on the table's kind is taken for it; --same-cpu-kind drops what has none
    rerun = trained_otherwise(committed, {0: -0.1}, machine=zen5)
    rerun["protocol"] = committed["protocol"]
    paths = [str(COMMITTED), write(tmp_path / "rerun.json", rerun)]
    main(["results", "difference", write(tmp_path / "t.json", table), "--against", *paths])
    held_out = capsys.readouterr().out.splitlines()[1]
    assert held_out.startswith("wldm held out: +0.20, +0.20, +0.30 (seeds 0, 3, 4)")  # seed 0: 0.1 - (-0.1)
    assert held_out.endswith(f"-> +0.23 [+0.09, +0.38], beyond the noise; seed 0 against {paths[1]}")
    main(["results", "difference", str(tmp_path / "t.json"), "--against", str(COMMITTED), "--same-cpu-kind"])
    assert capsys.readouterr().out.splitlines()[1].startswith("wldm held out: +0.20, +0.30 (seeds 3, 4)")
    other_eval = copy.deepcopy(table)
    other_eval["protocol"]["eval"]["runs_per_video"] = 1
    with pytest.raises(MergeConflict, match=r"evaluated under other protocols: \['eval'\]"):
        paired_differences(other_eval, committed)
    with pytest.raises(MergeConflict, match="not the same table: suite 'kitchen' against 'metaworld'"):
        paired_differences(dict(table, suite="kitchen"), committed)
    with pytest.raises(MergeConflict, match=r"row 'wldm' has no 'sampled' bins; it has \['argmax'\]"):
        paired_differences(table, committed, bins="sampled")
