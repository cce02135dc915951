"""A one-line description of the machine a measurement ran on (benchmarks, wall-time estimates)."""

from __future__ import annotations

import os
import platform


def machine() -> str:
    """One line: CPU model, cores this process may use, torch threads, versions."""
    import torch
    import torchrl

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (
        f"{cpu}, {len(os.sched_getaffinity(0))} cores available, {torch.get_num_threads()} torch thread(s), "
        f"Python {platform.python_version()}, torch {torch.__version__}, torchrl {torchrl.__version__}"
    )
