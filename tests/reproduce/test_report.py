"""The front page (`wldm report`), its intervals, and publishing a table into results/."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from wldm.machine import cpu_of
from wldm.reproduce.frontpage import load_tables, report
from wldm.reproduce.intervals import cell_interval, paired_difference
from wldm.reproduce.publish import publish

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
COMBOS = ("ODWB", "DOBW", "DBWO")


def _scores(rng, shift: float = 0.0) -> dict[str, list[float]]:
    return {c: list(np.clip(rng.integers(0, 5, 30) + shift, 0, 4)) for c in COMBOS}


def test_front_page_is_what_the_committed_tables_give():
    """results/README.md is generated: regenerating it from the committed JSONs and evaluations gives it
    byte for byte (a hand edit, or a table changed without `wldm report`, fails here)."""
    assert report(RESULTS, figures=False, write=False) == (RESULTS / "README.md").read_text()


def test_front_page_shows_every_table1_on_its_first_screen():
    page = (RESULTS / "README.md").read_text().splitlines()
    first_screen = "\n".join(page[:25])
    assert "| Table 1, held out | Meta-World | paper | Franka Kitchen | paper |" in first_screen
    assert "| WL-DM |" in first_screen and "2.57" in first_screen and "2.33" in first_screen  # the paper's
    assert len(page) <= 150


def test_results_folder_keeps_one_layout():
    assert len(list(RESULTS.iterdir())) <= 15
    for table in load_tables(RESULTS):  # every published seed reads its episodes back
        assert table.rows and all(r.scores["heldout"] for r in table.rows.values())


def test_one_seed_interval_resamples_episodes_and_covers_its_mean():
    rng = np.random.default_rng(3)
    scores = _scores(rng)
    interval = cell_interval([scores])
    assert interval.mean == pytest.approx(np.mean([np.mean(v) for v in scores.values()]))
    assert interval.low < interval.mean < interval.high
    assert interval.high - interval.low < 1.0  # 90 episodes of 0-4: about +-0.3
    assert cell_interval([scores]) == interval  # a fixed generator: the page regenerates byte for byte


def _shifted(per_seed: dict[int, dict[str, list[float]]], shifts: list[float]) -> dict[int, dict[str, list[float]]]:
    return {s: {c: [x + shift for x in v] for c, v in per_seed[s].items()} for s, shift in zip(per_seed, shifts)}


def test_seed_interval_is_students_t_over_the_seeds_avgs():
    rng = np.random.default_rng(4)
    base = _scores(rng)
    seeds = list(_shifted({s: base for s in range(3)}, [0.0, 1.0, 2.0]).values())  # Avgs a, a + 1, a + 2
    a = np.mean([np.mean(base[c]) for c in COMBOS])
    interval = cell_interval(seeds)
    half = 4.302653 * 1.0 / np.sqrt(3)  # t(2) at 97.5% x sd 1 / sqrt(3)
    assert interval.mean == pytest.approx(a + 1)
    assert interval.low == pytest.approx(a + 1 - half, abs=1e-5) and interval.high == pytest.approx(a + 1 + half, abs=1e-5)
    assert interval.low < a and interval.high > a + 2  # wider than the seeds' range, as 3 seeds warrant


def test_paired_difference_pairs_seeds_and_says_beyond_the_noise():
    rng = np.random.default_rng(5)
    reference = {s: _scores(rng) for s in range(3)}
    better = {s: {c: [x + 1.0 for x in v] for c, v in per.items()} for s, per in reference.items()}
    same = paired_difference(reference, reference)
    assert (same.mean, same.low, same.high) == (0.0, 0.0, 0.0) and not same.excludes_zero
    up = paired_difference(better, reference)  # +1 on every seed: the pairing removes the seeds' spread
    assert up.mean == pytest.approx(1.0) and up.low == pytest.approx(1.0) and up.excludes_zero
    other = {s: _scores(rng) for s in range(3)}  # another draw of the same scores: inside the noise
    assert not paired_difference(other, reference).excludes_zero
    with pytest.raises(ValueError, match="no seed in common"):
        paired_difference({7: reference[0]}, reference)


def test_three_seeds_that_agree_in_sign_are_not_yet_beyond_the_noise():
    """Over 3 seeds, differences of +0.2, +1.0 and +0.6 have the same sign but a spread as large as their
    mean: t(2) keeps 0 inside. Five tightly spread seeds exclude it."""
    rng = np.random.default_rng(6)
    reference = {s: _scores(rng) for s in range(5)}
    few = paired_difference(_shifted({s: reference[s] for s in range(3)}, [0.2, 1.0, 0.6]), reference)
    assert few.mean == pytest.approx(0.6) and few.low < 0 < few.high and not few.excludes_zero
    assert few.high - few.low == pytest.approx(2 * 4.302653 * 0.4 / np.sqrt(3), abs=1e-5)
    many = paired_difference(_shifted(reference, [0.5, 0.6, 0.7, 0.8, 0.9]), reference)
    assert many.mean == pytest.approx(0.7) and many.low > 0.45 and many.excludes_zero


def _table_with_evals(tmp_path: Path, source: str = "table2", rows: dict[str, str] | None = None,
                      name: str | None = None) -> tuple[Path, Path]:
    """A committed table's JSON, with ``rows`` (label: the committed row it is) and the folder of their
    evaluations, copied out of results/; ``name``: the table it is published as."""
    table = json.loads((RESULTS / "metaworld" / f"{source}.json").read_text())
    rows = rows or {"wldm": "wldm", "wldm_no_mi_plus": "wldm_no_mi_plus"}
    keep = {label: table["rows"][committed] for label, committed in rows.items()}
    table["rows"], table["table"] = keep, name or table["table"]
    evals = tmp_path / "evals"
    evals.mkdir()
    for row in keep.values():
        for per_split in row.pop("evals"):
            for rel in per_split.values():
                shutil.copy(RESULTS / rel, evals / Path(rel).name)
    path = tmp_path / "table2.json"
    path.write_text(json.dumps(table))
    return path, evals


def test_publish_copies_the_evaluations_and_the_page_reads_them(tmp_path):
    path, evals = _table_with_evals(tmp_path)
    results = tmp_path / "results"
    into = publish(path, [evals], results, command="wldm reproduce table2 --quick")
    saved = json.loads(into.read_text())
    assert into == results / "metaworld" / "table2.json"
    for row in saved["rows"].values():
        assert len(row["evals"]) == len(row["seeds"]) >= 3
        assert all((results / rel).is_file() for e in row["evals"] for rel in e.values())
        assert all(e["heldout"].startswith("runs/metaworld/table2/") for e in row["evals"])
    page = report(results)
    # the page's difference: the mean over the seeds both rows hold of the per-seed difference of their Avgs
    held_out = {label: dict(zip(row["seeds"], row["heldout_ordered"])) for label, row in saved["rows"].items()}
    shift = np.mean([held_out["wldm_no_mi_plus"][s] - held_out["wldm"][s] for s in held_out["wldm_no_mi_plus"]])
    assert f"WL-DM w/o MI+ held out ({shift:+.2f})" in page and "wldm reproduce table2 --quick" in page
    # the page names the CPU kind each seed was evaluated on: an exact rerun needs the same kind
    wldm = saved["rows"]["wldm"]
    kinds = {seed: cpu_of(json.loads((results / e["heldout"]).read_text())["provenance"]["machine"])
             for seed, e in zip(wldm["seeds"], wldm["evals"])}
    assert len(set(kinds.values())) == 2  # the committed WL-DM row: seeds trained on Zen 3 and on Zen 5
    first_kind = [seed for seed in wldm["seeds"] if kinds[seed] == kinds[0]]
    assert f"on {kinds[0]} for WL-DM seeds {', '.join(map(str, first_kind))}" in page
    assert (results / "metaworld" / "tables.png").stat().st_size > 10_000
    assert publish(path, [evals], results) == into  # again: the same seeds merge, nothing changes
    assert json.loads(into.read_text())["rows"] == saved["rows"]


def test_publish_refuses_a_seed_without_its_evaluation_and_writes_nothing(tmp_path):
    path, evals = _table_with_evals(tmp_path)
    missing = sorted(evals.glob("*no_mi_plus_seed1-heldout*"))
    assert missing
    missing[0].unlink()
    results = tmp_path / "results"
    with pytest.raises(ValueError, match=r"row 'wldm_no_mi_plus', seed 1: no evaluation .* held"):
        publish(path, [evals], results)
    assert not results.exists()


def test_a_row_with_a_base_is_compared_with_it_not_with_wldm(tmp_path):
    """Table 7: WL-DM's loss on another backbone against that backbone alone (the paper row's ``against``).
    Two committed rows stand in for it: Table 1's V-DT as the base, its WL-DM as WL-DM+V-DT."""
    path, evals = _table_with_evals(tmp_path, "table1", {"vdt": "vdt", "wldm_vdt": "wldm"}, name="table7")
    results = tmp_path / "results"
    saved = json.loads(publish(path, [evals], results).read_text())
    page = report(results, figures=False)
    held_out = {label: dict(zip(row["seeds"], row["heldout_ordered"])) for label, row in saved["rows"].items()}
    shift = np.mean([held_out["wldm_vdt"][s] - held_out["vdt"][s] for s in held_out["vdt"]])
    assert "### Table 7: WL-DM's loss on the V-DT and VIMA backbones" in page
    assert "| held out − base | training − base |" in page
    assert f"WL-DM+V-DT − V-DT held out ({shift:+.2f})" in page
    line = next(ln for ln in page.splitlines() if ln.startswith("| WL-DM+V-DT |"))
    assert line.split(" | ")[5].strip("*").startswith(f"{shift:+.2f}")  # (bold where beyond the noise)
    assert next(ln for ln in page.splitlines() if ln.startswith("| V-DT |")).endswith("|  |  |")  # the base: none
