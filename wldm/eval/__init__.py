"""Held-out evaluation: success counts with TorchRL collectors, tables."""

from wldm.eval.evaluate import EvalReport, evaluate

__all__ = ["EvalReport", "evaluate"]
