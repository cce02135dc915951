"""Every benchmark in bench/ runs: one round at tiny sizes, as a user would start it, so that none breaks
unnoticed. (Their numbers are the benchmarks' business, in bench/RESULTS-*.md, never a test's.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wldm.data.collect import CollectConfig, collect

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
KEPT = {"env_speed", "eval_speed", "memory_scale", "method_speed", "train_speed", "plain_wldm", "same_results",
        "data_sensitivity", "bench_common", "gpu_check"}


@pytest.fixture(scope="module")
def tiny_mw(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "mw"
    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8), out,
                   progress=False)


def run_bench(name: str, *args: str, timeout: int = 300) -> str:
    done = subprocess.run([sys.executable, str(BENCH / f"{name}.py"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, f"bench/{name}.py failed:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done.stdout


def test_bench_holds_only_the_benchmarks_and_the_regression_tools():
    assert {p.stem for p in BENCH.glob("*.py")} == KEPT


def test_train_and_method_speed_run(tmp_path):
    out = run_bench("train_speed", "--batch", "2", "--per-video", "2", "--rounds", "1", "--steps", "1",
                    "--methods", "wldm", "--batches", "1", "--threads", "1", "--out", str(tmp_path / "train.md"))
    assert "WLDMLoss eager" in out and (tmp_path / "train.md").read_text().strip()
    out = run_bench("method_speed", "--batch", "2", "--steps", "1", "--methods", "wldm", "vbet")
    assert "| wldm | eager |" in out and "| vbet | eager |" in out


def test_env_and_eval_speed_run(tiny_mw, tmp_path):
    run_bench("env_speed", "--steps", "10", "--envs", "1", "--out", str(tmp_path / "env.md"))
    assert "| 1 |" in (tmp_path / "env.md").read_text()
    run_bench("eval_speed", "--dataset", str(tiny_mw), "--envs", "1", "--steps", "10", "--batches", "2",
              "--repeats", "1", "--backends", "serial", "--out", str(tmp_path / "eval.md"))
    assert "| serial | 1 | 1 |" in (tmp_path / "eval.md").read_text()


def test_memory_scale_runs(tiny_mw, tmp_path):
    run_bench("memory_scale", "--dataset", str(tiny_mw), "--work", str(tmp_path / "work"), "--demos", "1",
              "--video-frames", "16", "--train-steps", "1", "--eval-steps", "5", "--out", str(tmp_path / "mem.md"))
    assert "peak RSS" in (tmp_path / "mem.md").read_text()


def test_same_results_finds_a_tree_identical_to_itself():
    out = run_bench("same_results", str(ROOT), str(ROOT))
    assert out.count("bit-identical") == 5 and "DIFFERENT" not in out


def test_data_sensitivity_runs():
    out = run_bench("data_sensitivity", "--combos", "DOWB", "--demos", "1")
    assert out.count("1 of 1 as collected first") == 5  # each setting, the first collection included


def test_gpu_check_runs_its_table_on_the_cpu(tiny_mw):
    """The GPU check's every step (train in fp32 and bf16, reload on the CPU, one episode each side), here
    with --device cpu: on a GPU machine the same command runs with --device cuda."""
    out = run_bench("gpu_check", "--device", "cpu", "--methods", "vbet", "--steps", "1", "--dataset", str(tiny_mw))
    rows = [line for line in out.splitlines() if line.startswith("| vbet |")]
    assert len(rows) == 2 and all("same weights" in r and r.count("ok (") == 2 for r in rows), out
