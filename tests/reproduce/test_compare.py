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
