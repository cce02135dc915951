"""Held-out evaluation: success counts with TorchRL collectors, tables, and pluggable episode metrics."""

from wldm.eval.evaluate import EvalReport, evaluate
from wldm.eval.metrics import register_metric, unregister_metric

__all__ = ["EvalReport", "evaluate", "register_metric", "unregister_metric"]
