"""The README's "Use it" examples run, in order, as one script: on a tiny dataset, for one short epoch and a
small evaluation (each substitution must still find its text, so an edited example edits this test)."""

from pathlib import Path

import pytest

from readme_blocks import readme_section
from wldm.data.collect import CollectConfig, collect

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readmes_examples_run(tmp_path):
    data = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    script = "\n".join(code for language, code in readme_section(README, "Use it") if language == "python")
    substitutions = [
        ('pixels=True, image_size=64', 'pixels=False'),  # (rendering adds nothing the example checks)
        ('load_dataset("data/mw")', f'load_dataset("{data}")'),
        ('make_policy("gpt", data, standardise_obs=True)',
         'make_policy("gpt", data, standardise_obs=True, hidden=32, layers=1, heads=2)'),
        ('for epoch in range(30):', 'for epoch in range(1):'),
        ('    for batch in data.train.sampler(batch_size=64, seed=epoch):',
         '    for _, batch in zip(range(2), data.train.sampler(batch_size=64, seed=epoch)):'),
        ('evaluate(parts.policy(), data)',
         'evaluate(parts.policy(), data, combos=["ODWB"], videos_per_combo=1, runs_per_video=1, '
         'max_episode_steps=20, progress=False)'),
    ]
    for old, new in substitutions:
        assert old in script, f"the README's example no longer holds {old!r}: update this test with it"
        script = script.replace(old, new)
    namespace: dict = {}
    exec(compile(script, str(README), "exec"), namespace)
    assert int(namespace["rollout"]["next", "success_count"][-1]) == 4  # the expert's episode, as the comment says
    assert namespace["batch"]["observation"].shape[1:] == (20, 20)
    assert namespace["batch"]["future", "video"].shape[1] == 41
    assert {"loss_bc", "loss_prior_bc", "loss_mi_minus", "loss_mi_plus"} <= set(namespace["losses"].keys())
    assert namespace["report"].per_combo()["ODWB"]["episodes"] == 1


@pytest.mark.parametrize("doc", ["environments", "data", "training", "reproduce"])
def test_the_readmes_reference_pages_exist_and_name_no_file_outside_the_repository(doc):
    page = README.parent / "docs" / f"{doc}.md"
    assert f"docs/{doc}.md" in README.read_text() and page.is_file()
    assert "../shared" not in page.read_text() and "../shared" not in README.read_text()
