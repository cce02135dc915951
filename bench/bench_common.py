"""Shared helpers of the benchmark scripts."""

from __future__ import annotations

from wldm.machine import machine  # noqa: F401  (the benchmarks' machine line)
