"""Confidence intervals of a table's cells and of paired differences, by a stated rule.

The rule (``wldm report`` quotes it on the page), 95%:

- A cell is one row's Avg: the mean over combinations of each combination's mean over its episodes,
  averaged over seeds. With two or more seeds, a seed is the unit: one seed's policy is one draw of the
  data and the training, and it plays every combination, so its combinations are not independent draws.
  The interval is Student's t over the per-seed Avgs (mean +- t(n-1) x sd / sqrt(n)). A seed's Avg carries
  its own episodes' noise, so this covers that too. A percentile bootstrap of 3 seeds cannot pass their
  range and says "beyond the noise" whenever all seeds agree in sign; t at n-1 degrees of freedom widens
  with few seeds as it should (t(2) = 4.30).
- With one seed, the episodes are resampled within each combination: a stratified percentile bootstrap
  (``scipy.stats.bootstrap``, 10,000 resamples, a fixed generator so that the page regenerates
  byte-identically), as rliable's stratified bootstrap is by task. It covers the episodes' noise only.
- A difference to a reference row (WL-DM) pairs the seeds the two rows share: the t interval of the
  per-seed differences of the Avg. With one shared seed, the two rows' episodes are resampled
  independently within each combination.

"Beyond the noise" means the difference's interval excludes 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import bootstrap, t

RESAMPLES = 10_000
LEVEL = 0.95
GENERATOR_SEED = 0

# per seed, per combination: that seed's episode scores on it
EpisodeScores = Sequence[Mapping[str, Sequence[float]]]


@dataclass(frozen=True)
class Interval:
    """A point estimate and its confidence interval."""

    mean: float
    low: float
    high: float

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def text(self, signed: bool = False) -> str:
        """``"2.02 [1.71, 2.33]"`` (``signed``: ``"+0.62 [+0.31, +0.93]"``)."""
        f = "{:+.2f}" if signed else "{:.2f}"
        return f"{f.format(self.mean)} [{f.format(self.low)}, {f.format(self.high)}]"


def _combos(per_seed: EpisodeScores) -> list[str]:
    if not per_seed:
        raise ValueError("a cell needs at least one seed's episodes")
    combos = list(per_seed[0])
    for scores in per_seed:
        if sorted(scores) != sorted(combos):
            raise ValueError(f"every seed must be evaluated on the same combinations; got {sorted(combos)} "
                             f"and {sorted(scores)}")
        if any(len(scores[c]) == 0 for c in combos):
            raise ValueError(f"a combination without episodes in {sorted(scores)}")
    return combos


def _signed_mean_of_means(signs: Sequence[float], n_strata: int):
    """The statistic: sum over samples of sign x mean, over ``n_strata`` (samples grouped by stratum)."""
    def statistic(*samples, axis=-1):
        total = sum(s * np.mean(x, axis=axis) for s, x in zip(signs, samples))
        return total / n_strata
    return statistic


def _bootstrap(samples: list[np.ndarray], signs: list[float], n_strata: int) -> Interval:
    statistic = _signed_mean_of_means(signs, n_strata)
    mean = float(statistic(*samples))
    if all(np.ptp(s) == 0 for s in samples):  # nothing varies: the interval is the point
        return Interval(mean, mean, mean)
    result = bootstrap(tuple(samples), statistic, n_resamples=RESAMPLES, confidence_level=LEVEL,
                       method="percentile", vectorized=True, paired=False,
                       rng=np.random.default_rng(GENERATOR_SEED))
    low, high = result.confidence_interval
    return Interval(mean, float(low), float(high))


def t_interval(values: Sequence[float] | np.ndarray) -> Interval:
    """Student's t interval of the mean of ``values`` (one per seed; at least two)."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        raise ValueError(f"a t interval needs at least two seeds' values, got {len(values)}")
    mean = float(np.mean(values))
    spread = float(np.std(values, ddof=1))
    if spread == 0:  # nothing varies: the interval is the point
        return Interval(mean, mean, mean)
    half = float(t.ppf(0.5 + LEVEL / 2, df=len(values) - 1)) * spread / np.sqrt(len(values))
    return Interval(mean, mean - half, mean + half)


def cell_interval(per_seed: EpisodeScores) -> Interval:
    """The Avg over combinations of one row and its interval (the module's rule). ``per_seed``: for each
    seed, ``{combination: [episode score, ...]}``."""
    combos = _combos(per_seed)
    if len(per_seed) == 1:
        samples = [np.asarray(per_seed[0][c], dtype=float) for c in combos]
        return _bootstrap(samples, [1.0] * len(samples), len(combos))
    return t_interval(np.array([_avg(scores, combos) for scores in per_seed]))


def paired_difference(row: Mapping[int, Mapping[str, Sequence[float]]],
                      reference: Mapping[int, Mapping[str, Sequence[float]]]) -> Interval:
    """``row`` minus ``reference`` over the seeds both hold (``{seed: {combination: [score, ...]}}``), and
    its interval (the module's rule)."""
    shared = sorted(set(row) & set(reference))
    if not shared:
        raise ValueError(f"no seed in common: {sorted(row)} against {sorted(reference)}")
    combos = _combos([row[s] for s in shared] + [reference[s] for s in shared])
    if len(shared) == 1:
        s = shared[0]
        samples, signs = [], []
        for c in combos:
            samples += [np.asarray(row[s][c], dtype=float), np.asarray(reference[s][c], dtype=float)]
            signs += [1.0, -1.0]
        return _bootstrap(samples, signs, len(combos))
    differences = np.array([_avg(row[s], combos) - _avg(reference[s], combos) for s in shared])
    return t_interval(differences)


def _avg(scores: Mapping[str, Sequence[float]], combos: list[str]) -> float:
    """One seed's Avg: the mean over combinations of the mean over each one's episodes."""
    return float(np.mean([np.mean(scores[c]) for c in combos]))
