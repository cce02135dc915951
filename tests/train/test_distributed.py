"""Data-parallel training (torchrun + DDP over gloo on CPU) follows single-process training."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from wldm.config import load_config
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.data.windows import shard_rows
from tiny_runs import ddp_overrides
from wldm.train import load_checkpoint, train

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "mw"
    cfg = CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8)
    return collect(cfg, out, progress=False)


def test_shard_rows_partition_a_batch():
    for n, world in [(64, 2), (50, 3), (7, 7)]:
        rows = [range(n)[shard_rows(n, r, world)] for r in range(world)]
        assert [i for r in rows for i in r] == list(range(n))
        assert max(map(len, rows)) - min(map(len, rows)) <= 1
    with pytest.raises(ValueError):
        shard_rows(1, 0, 2)


def test_sampler_shards_are_the_global_batch(tiny):
    split = load_dataset(tiny).train
    full = next(split.sampler(9, seed=3, per_video=2).iter_epoch(0))
    parts = [next(split.sampler(9, seed=3, per_video=2).iter_epoch(0, shard=(r, 2))) for r in range(2)]
    for key in full.keys(True, True):
        assert torch.equal(torch.cat([p[key] for p in parts]), full[key]), key


def _kill_processes_naming(marker: str) -> None:
    """SIGKILL every process whose command line holds ``marker`` (torchrun starts each rank in a session of
    its own, so killing torchrun's process group can leave a rank behind, holding the output pipes)."""
    for proc_dir in Path("/proc").glob("[0-9]*"):
        try:
            if marker in (proc_dir / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"):
                os.kill(int(proc_dir.name), signal.SIGKILL)
        except (OSError, ValueError):
            continue


def _run(cmd: list[str], marker: Path, timeout: int = 300) -> str:
    """``cmd`` in its own process group; on a timeout it and every process naming ``marker`` (the test's own
    folder: the ranks) are killed and the test fails with their output. Returns stdout."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _kill_processes_naming(str(marker))
        out, err = proc.communicate(timeout=60)
        pytest.fail(f"{cmd[:6]} did not finish in {timeout} s:\n" + out[-3000:] + err[-3000:])
    assert proc.returncode == 0, out[-3000:] + err[-3000:]
    return out


@pytest.mark.parametrize("method", ["wldm", "vbet"])
def test_two_gloo_processes_give_the_gradient_of_one_unclipped(tiny, tmp_path, method):
    """The first backward's gradients, no optimizer and no clipping in between: two DDP processes, each on its
    shard, give the single process's gradient of the same global batch (a wrong scale would show here; Adam
    and clipping hide it in the weights)."""
    args = ddp_overrides(tiny, tmp_path, method)
    _run([sys.executable, str(ROOT / "tests" / "ddp_gradients.py"), str(tmp_path / "one.pt"), *args], tmp_path)
    _run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
          str(ROOT / "tests" / "ddp_gradients.py"), str(tmp_path / "two.pt"), *args], tmp_path)
    one, two = torch.load(tmp_path / "one.pt"), torch.load(tmp_path / "two.pt")
    assert one.keys() == two.keys() and len(one) > 10
    norms = []
    def error(a: torch.Tensor, b: torch.Tensor) -> float:  # the largest difference, relative to b's scale
        return float((a - b).abs().max() / b.abs().max().clamp_min(1e-12))

    for name, grad in one.items():
        assert error(two[name], grad) < 1e-5, (name, error(two[name], grad))  # float rounding: ~1e-6 seen
        norms.append(grad.norm())
    assert sum(norms) > 1e-3  # gradients that are there to compare
    assert all(error(g / 2, one[k]) > 0.4 for k, g in two.items() if one[k].abs().max() > 0)  # a wrong scale fails


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_two_nodes_on_localhost_give_the_gradient_of_one(tiny, tmp_path):
    """The multi-node form of the command (docs/training.md): two ``torchrun --nnodes 2`` launchers, node ranks 0
    and 1, meeting at one address, stand in for two machines; their gradient is the single process's."""
    args = ddp_overrides(tiny, tmp_path, "wldm")
    _run([sys.executable, str(ROOT / "tests" / "ddp_gradients.py"), str(tmp_path / "one.pt"), *args], tmp_path)
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    nodes = [subprocess.Popen([sys.executable, "-m", "torch.distributed.run", "--nnodes", "2", "--nproc_per_node", "1",
                               "--node_rank", str(rank), "--master_addr", "127.0.0.1", "--master_port", str(port),
                               str(ROOT / "tests" / "ddp_gradients.py"), str(tmp_path / "two.pt"), *args],
                              cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=True) for rank in (0, 1)]
    try:
        outputs = [node.communicate(timeout=300)[0] for node in nodes]
    except subprocess.TimeoutExpired:
        for node in nodes:
            os.killpg(node.pid, signal.SIGKILL)
        _kill_processes_naming(str(tmp_path))
        pytest.fail("the two torchrun nodes did not finish in 300 s")
    assert [node.returncode for node in nodes] == [0, 0], outputs
    assert [f"rank {rank} of world 2" in out for rank, out in enumerate(outputs)] == [True, True], outputs
    one, two = torch.load(tmp_path / "one.pt"), torch.load(tmp_path / "two.pt")
    assert one.keys() == two.keys() and len(one) > 10
    for name, grad in one.items():
        assert float((two[name] - grad).abs().max() / grad.abs().max().clamp_min(1e-12)) < 1e-5, name


@pytest.mark.parametrize("method", ["wldm", "vbet"])
def test_two_gloo_processes_train_like_one(tiny, tmp_path, method):
    """``torchrun --nproc_per_node 2`` gives the parameters of a single process with the same global batch."""
    single = train(load_config("train", ddp_overrides(tiny, tmp_path / "single", method)))
    _run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
          "-m", "wldm", "train", *ddp_overrides(tiny, tmp_path / "ddp", method)], tmp_path)
    a, b = load_checkpoint(Path(single) / "last.pt"), load_checkpoint(tmp_path / "ddp" / "last.pt")
    assert a["step"] == b["step"] == 3
    for key, value in a["model"].items():
        got = b["model"][key]
        if key.endswith("attn.kv.bias"):
            # the key bias has an exactly zero gradient (softmax ignores a shift), so Adam
            # turns float noise into steps of up to lr: compare the value bias only
            H = value.shape[0] // 2
            assert (got[:H] - value[:H]).abs().max() <= 2 * 3 * 3e-4, key
            got, value = got[H:], value[H:]
        torch.testing.assert_close(got, value, rtol=1e-4, atol=1e-5, msg=key)
    # only rank 0 wrote: one log directory, no stray temporary files
    assert not list((tmp_path / "ddp").glob(".*.tmp"))
