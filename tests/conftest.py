import pytest
import torch

import wldm  # noqa: F401  (selects the headless OpenGL backend before mujoco is imported)

# Test models are tiny: one intra-op thread is fastest, and it avoids OpenMP
# spin-waiting when env worker processes share the two cores.
torch.set_num_threads(1)


@pytest.fixture(scope="session", autouse=True)
def repository_results_untouched():
    """No test writes into the repository's ``results/`` (tables' JSON goes to each test's ``results_dir``)."""
    from pathlib import Path

    results = Path(__file__).resolve().parents[1] / "results"
    listing = lambda: sorted((str(p), p.stat().st_mtime_ns) for p in results.rglob("*"))  # noqa: E731
    before = listing()
    yield
    added = sorted(set(listing()) - set(before))
    assert not added, f"tests wrote into {results}: {[p for p, _ in added]}"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny Meta-World dataset (tiny_runs.collect_tiny), collected once per test module."""
    from tiny_runs import collect_tiny

    return collect_tiny(tmp_path_factory.mktemp("tiny") / "mw")


@pytest.fixture
def kmeans():
    """Eight action bins of the Meta-World action space."""
    from wldm.data import ActionKMeans

    torch.manual_seed(0)
    return ActionKMeans(torch.rand(8, 4) * 2 - 1)
