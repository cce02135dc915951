"""Shared helpers of the benchmark scripts."""

from __future__ import annotations

from types import SimpleNamespace

from wldm.machine import machine  # noqa: F401  (the benchmarks' machine line)

PAPER_SIZE = ["model.hidden=120", "model.layers=6", "model.heads=6"]  # the paper's Meta-World GPT


def build_method(method: str, kmeans, obs_dim: int = 20, overrides: tuple[str, ...] = ()):
    """``(parts, loss)`` of ``method`` as ``wldm train experiment=mw method=<method>`` builds them
    (:func:`wldm.methods.build`), at the paper's size, without dropout and on raw observations (the
    plain-PyTorch reference has neither), with the KL weighted from the first step (as from epoch 10 on),
    over ``kmeans`` and ``obs_dim`` instead of a dataset."""
    from wldm.config import load_config
    from wldm.methods import build

    cfg = load_config("train", ["experiment=mw", f"method={method}", *PAPER_SIZE, "model.dropout=0",
                                  "model.standardise_obs=false", "ib_alphas.alpha1=1.0e-3", *overrides])
    shapes = SimpleNamespace(obs_dim=obs_dim, act_dim=kmeans.centers.shape[1], kmeans=kmeans, meta={})
    return build(cfg, shapes)
