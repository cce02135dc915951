"""A one-line description of the machine a measurement ran on (benchmarks, wall-time estimates)."""

from __future__ import annotations

import os
import platform
import re


def cpu_description() -> str:
    """The CPU's model name, with its family and model numbers and widest vector extension (AMD EPYC names
    several generations alike, and floating-point results may follow the extension a library dispatches to)."""
    cpu = platform.processor() or platform.machine()
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if not line.strip():
                    break  # the first processor is enough
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        return cpu
    flags = set(fields.get("flags", "").split())
    vector = next((v for v in ("avx512f", "avx2", "avx", "sse4_2") if v in flags), "")
    details = [f"family {fields['cpu family']} model {fields['model']}" if "cpu family" in fields else "",
               vector + (" avx512_bf16" if "avx512_bf16" in flags else "")]
    details = [d for d in details if d]
    return fields.get("model name", cpu) + (f" ({', '.join(details)})" if details else "")


def cpu_of(machine_line: str) -> str:
    """The :func:`cpu_description` that begins a :func:`machine` line (e.g. one stamped in a results JSON)."""
    return re.sub(r", \d+ cores available.*$", "", machine_line).strip()


def machine() -> str:
    """One line: CPU model, cores this process may use, torch threads, versions."""
    import torch
    import torchrl

    cpu = cpu_description()
    return (
        f"{cpu}, {len(os.sched_getaffinity(0))} cores available, {torch.get_num_threads()} torch thread(s), "
        f"Python {platform.python_version()}, torch {torch.__version__}, torchrl {torchrl.__version__}"
    )
