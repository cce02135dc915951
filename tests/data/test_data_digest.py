"""The Meta-World data a fresh clone collects is the data the committed results were made on: two of its
demonstrations, collected again here, bit for bit; and the commands that check a dataset against a
published hash and locate where two collections part."""

import json
from pathlib import Path

import pytest

from wldm.cli import main
from wldm.data.collect import CollectConfig, collect
from wldm.data.digest import demonstration_digests, differences

REFERENCE = Path(__file__).resolve().parent / "mw_seed0_demonstrations.json"


@pytest.fixture(scope="module")
def two_demos(tmp_path_factory) -> Path:
    """The first planned demonstration of a training and of a held-out order of `wldm collect --suite metaworld`."""
    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path_factory.mktemp("two") / "mw", progress=False)


def test_a_short_collection_gives_the_demonstrations_of_the_committed_dataset(two_demos):
    """A change of the scene, the expert, the collection or the machine's arithmetic fails here (as the
    Meta-World data behind the results once changed unseen: docs/data.md, "Reproducing the data")."""
    reference = json.loads(REFERENCE.read_text())
    assert reference["dataset_hash"].startswith("c26db430")  # the hash docs/data.md gives
    digests = demonstration_digests(two_demos)
    assert sorted(digests) == ["DOWB/1817441348", "ODWB/1369798745"]
    assert not differences({k: reference["demonstrations"][k] for k in digests}, digests)


def test_differences_name_the_demonstration_and_its_first_differing_step(two_demos):
    digests = demonstration_digests(two_demos)
    other = json.loads(json.dumps(digests))
    other["DOWB/1817441348"]["steps"][7] = "00000000"
    other["DOWB/1817441348"]["sha256"] = "0" * 64
    del other["ODWB/1369798745"]
    assert differences(other, digests) == ["ODWB/1369798745: not in the reference",
                                           f"DOWB/1817441348: differs from step 7 on ({digests['DOWB/1817441348']['length']} "
                                           f"steps in the reference, {digests['DOWB/1817441348']['length']} here)"]


def test_data_verify_checks_the_hash_published_beside_the_results(two_demos, tmp_path, capsys):
    from wldm.data.storage import DatasetHashMismatch

    own = json.loads((two_demos / "meta.json").read_text())["hash"]
    assert main(["data", "verify", str(two_demos), "--expect", own[:8]]) == 0
    assert f"hash {own} (as expected)" in capsys.readouterr().out
    with pytest.raises(DatasetHashMismatch, match=rf"hash {own[:16]}\.\.\., expected c26db4306e81dc2e\.\.\.: not "
                                                  "the dataset the results were made on"):
        main(["data", "verify", str(two_demos), "--expect", "c26db4306e81dc2e6fe3"])
    with pytest.raises(ValueError, match="expected a dataset hash of 8 or more hex digits"):
        main(["data", "verify", str(two_demos), "--expect", "c26d"])
    # the digests written and compared by the command line
    assert main(["data", "digest", str(two_demos), "--write", str(tmp_path / "d.json")]) == 0
    assert main(["data", "digest", str(two_demos), "--compare", str(tmp_path / "d.json")]) == 0
    written = json.loads((tmp_path / "d.json").read_text())
    written["ODWB/1369798745"]["sha256"] = "f" * 64
    (tmp_path / "d.json").write_text(json.dumps(written))
    assert main(["data", "digest", str(two_demos), "--compare", str(tmp_path / "d.json")]) == 1
