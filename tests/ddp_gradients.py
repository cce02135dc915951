"""One backward of a training config's first batch, its gradients saved by rank 0: run alone, or under
``torchrun --nproc_per_node N`` (DDP over gloo, each process on its shard). ``tests/test_distributed.py``
compares the two. Usage: ``python tests/ddp_gradients.py OUT.pt key=value ...`` (train overrides)."""

import os
import sys

import torch

from wldm.config import load_config
from wldm.data import load_dataset
from wldm.methods import build
from wldm.train import init_distributed, seed_everything, set_batch_shard, window_sampler

out, overrides = sys.argv[1], sys.argv[2:]
cfg = load_config("train", overrides)
torch.set_num_threads(1)
rank, world = 0, int(os.environ.get("WORLD_SIZE", "1"))
if world > 1:
    rank, world, _, _ = init_distributed(torch.device("cpu"))
print(f"rank {rank} of world {world} (SLURM job {os.environ.get('SLURM_JOB_ID')})", flush=True)
seed_everything(int(cfg.seed))  # as train(): the same initial weights and noise in every process
data = load_dataset(cfg.dataset)
parts, loss = build(cfg, data)
loss.train()
sampler = window_sampler(cfg, data)
model = loss
if world > 1:
    from torch.nn.parallel import DistributedDataParallel as DDP

    model = DDP(loss)
    set_batch_shard(loss, sampler, 0, int(cfg.batch_size), rank, world)
batch = next(iter(sampler.iter_epoch(0, shard=(rank, world) if world > 1 else None)))
losses = model(batch)
sum(v for k, v in losses.items() if k.startswith("loss_")).backward()
if rank == 0:
    torch.save({name: p.grad.clone() for name, p in loss.named_parameters() if p.grad is not None}, out)
if world > 1:
    torch.distributed.barrier()  # rank 0 has written before any process tears the group down (as train() does)
    torch.distributed.destroy_process_group()
