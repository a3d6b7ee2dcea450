"""Aggregate statistics over runs: interquartile mean, percentile-bootstrap intervals, and the
comparison of two configurations (difference, its interval, probability of improvement, power).

These follow rliable's definitions (Agarwal et al., 2021): the IQM is the mean of the middle 50%
of the values (scipy.stats.trim_mean with proportion 0.25: int(0.25 n) values cut from each end),
the confidence interval is a percentile bootstrap over runs, and the probability of improvement is
P(X > Y) + P(X = Y) / 2 over pairs of runs. Everything is plain numpy and seeded, so the same runs
always give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean after cutting int(0.25 n) values from each end."""
    x = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if x.size == 0:
        raise ValueError("iqm of no values")
    cut = int(0.25 * x.size)
    return float(x[cut : x.size - cut].mean())


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic``: resample the runs with replacement."""
    rng = np.random.default_rng(seed)
    samples = _resamples(values, rng, resamples)
    return _percentile_interval(np.array([statistic(s) for s in samples]), confidence)


def _resamples(values: Sequence[float] | np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` resamples of the runs with replacement, one per row."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("bootstrap of no values")
    return x[rng.integers(0, x.size, size=(n, x.size))]


def _percentile_interval(estimates: np.ndarray, confidence: float) -> tuple[float, float]:
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(estimates, [alpha, 1.0 - alpha])
    return float(low), float(high)


def difference_ci(
    treatment: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``statistic(treatment) - statistic(baseline)``, the runs of
    each resampled with replacement on their own (independent seeds, as two configurations' runs
    are). An interval that holds 0 leaves the sign of the difference undecided."""
    rng = np.random.default_rng(seed)
    samples_a = _resamples(treatment, rng, resamples)
    samples_b = _resamples(baseline, rng, resamples)
    estimates = np.array([statistic(x) - statistic(y) for x, y in zip(samples_a, samples_b, strict=True)])
    return _percentile_interval(estimates, confidence)


@dataclass
class Summary:
    n: int
    mean: float
    std: float
    iqm: float
    ci_low: float
    ci_high: float


def summarise(values: Sequence[float], seed: int = 0) -> Summary:
    x = np.asarray(values, dtype=np.float64)
    # An inf in a hand-edited progress.csv gives inf or NaN here, not a numpy warning on stderr.
    with np.errstate(invalid="ignore", over="ignore"):
        low, high = bootstrap_ci(x, seed=seed)
        # The sample std (ddof 1): these are a few seeds drawn from many; NaN for a single run.
        std = float(x.std(ddof=1)) if x.size > 1 else float("nan")
        return Summary(int(x.size), float(x.mean()), std, iqm(x), low, high)


MIN_SEEDS_FOR_CI = 5
"""Under this many seeds a configuration's percentile-bootstrap interval is (at 3 seeds exactly)
the range of its seeds, whose coverage is far from 95% (:func:`bootstrap_coverage`); comparisons
then give the range over pairs of seeds instead and say so."""


def _iqm_last_axis(x: np.ndarray) -> np.ndarray:
    """:func:`iqm` of every row of ``x`` (along its last axis) at once."""
    x = np.sort(x, axis=-1)
    n = x.shape[-1]
    cut = int(0.25 * n)
    return x[..., cut : n - cut].mean(axis=-1)


def probability_of_improvement(
    treatment: Sequence[float] | np.ndarray, baseline: Sequence[float] | np.ndarray
) -> float:
    """P(a treatment run beats a baseline run): over every pair of runs, 1 for a win, 1/2 for a tie
    (rliable's probability of improvement, the Mann-Whitney U over the number of pairs)."""
    x = np.asarray(treatment, dtype=np.float64).ravel()
    y = np.asarray(baseline, dtype=np.float64).ravel()
    if x.size == 0 or y.size == 0:
        raise ValueError("probability of improvement of no values")
    wins = (x[:, None] > y[None, :]).mean()
    ties = (x[:, None] == y[None, :]).mean()
    return float(wins + 0.5 * ties)


@dataclass(frozen=True)
class Interval:
    low: float
    high: float
    kind: Literal["ci", "pairs", "range"]
    """``ci``: the 95% percentile bootstrap; under :data:`MIN_SEEDS_FOR_CI` seeds, ``range``: one
    configuration's seeds' range, ``pairs``: the range of the differences over every pair of seeds."""

    @property
    def sign(self) -> int:
        """+1 or -1 where the interval excludes 0 (the sign is decided), else 0."""
        return 1 if self.low > 0 else -1 if self.high < 0 else 0


def iqm_interval(values: Sequence[float] | np.ndarray, resamples: int = 2000, seed: int = 0) -> Interval:
    """The interval of one configuration's IQM a table should show: the 95% percentile bootstrap
    from :data:`MIN_SEEDS_FOR_CI` runs on, the runs' range (what the bootstrap gives at 3) below."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("interval of no values")
    if x.size >= MIN_SEEDS_FOR_CI:
        return Interval(*bootstrap_ci(x, resamples=resamples, seed=seed), "ci")
    return Interval(float(x.min()), float(x.max()), "range")


def difference_interval(
    treatment: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    resamples: int = 2000,
    seed: int = 0,
) -> Interval:
    """The interval of IQM(treatment) - IQM(baseline) a table should show: the percentile bootstrap
    (:func:`difference_ci`) when both have at least :data:`MIN_SEEDS_FOR_CI` runs, else the range of
    the differences between any treatment run and any baseline run, which decides the sign only
    where every run of one beats every run of the other."""
    x = np.asarray(treatment, dtype=np.float64).ravel()
    y = np.asarray(baseline, dtype=np.float64).ravel()
    if x.size == 0 or y.size == 0:
        raise ValueError("difference of no values")
    if min(x.size, y.size) >= MIN_SEEDS_FOR_CI:
        low, high = difference_ci(x, y, resamples=resamples, seed=seed)
        return Interval(low, high, "ci")
    return Interval(float(x.min() - y.max()), float(x.max() - y.min()), "pairs")


POWER_GRID = (5, 10, 15, 20, 25, 30, 40, 50, 60, 80, 100, 120, 150, 200)
"""Seeds per configuration at which :func:`seeds_for_power` tries a simulated experiment."""


def decision_power(
    treatment: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    n: int,
    experiments: int = 200,
    resamples: int = 200,
    seed: int = 0,
) -> float:
    """The chance that an experiment of ``n`` seeds per configuration decides the sign of the
    observed IQM difference: ``experiments`` times, draw ``n`` runs with replacement from each
    configuration's observed values, and count how often the 95% percentile-bootstrap interval of
    the IQM difference (``resamples`` resamples, each configuration on its own) excludes 0 on the
    observed side."""
    x = np.asarray(treatment, dtype=np.float64).ravel()
    y = np.asarray(baseline, dtype=np.float64).ravel()
    if x.size == 0 or y.size == 0:
        raise ValueError("power of no values")
    sign = np.sign(iqm(x) - iqm(y))
    if sign == 0:
        return 0.0
    rng = np.random.default_rng(seed)
    decided = 0
    chunk = max(1, 2_000_000 // (resamples * n))  # bounds the memory of one block of experiments
    for start in range(0, experiments, chunk):
        m = min(chunk, experiments - start)
        a = x[rng.integers(0, x.size, size=(m, n))]
        b = y[rng.integers(0, y.size, size=(m, n))]
        ra = np.take_along_axis(a[:, None, :], rng.integers(0, n, size=(m, resamples, n)), axis=2)
        rb = np.take_along_axis(b[:, None, :], rng.integers(0, n, size=(m, resamples, n)), axis=2)
        estimates = _iqm_last_axis(ra) - _iqm_last_axis(rb)
        low, high = np.quantile(estimates, [0.025, 0.975], axis=1)
        decided += int(np.sum(low > 0) if sign > 0 else np.sum(high < 0))
    return decided / experiments


def seeds_for_power(
    treatment: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    power: float = 0.8,
    grid: Sequence[int] = POWER_GRID,
    seed: int = 0,
) -> int | None:
    """The fewest seeds per configuration (of ``grid``) at which :func:`decision_power` reaches
    ``power``; None where even the grid's largest does not (or the observed IQMs are equal: no sign
    to decide). Power grows with the seeds, so the grid is bisected."""
    grid = sorted(grid)
    if decision_power(treatment, baseline, grid[-1], seed=seed) < power:
        return None
    low, high = 0, len(grid) - 1  # grid[high] reaches the power
    while low < high:
        mid = (low + high) // 2
        if decision_power(treatment, baseline, grid[mid], seed=seed) >= power:
            high = mid
        else:
            low = mid + 1
    return grid[high]


MIN_SEEDS_FOR_VERDICT = 3
"""Seeds each configuration needs before a verdict says better or worse. With fewer, even seeds
that all fall on one side are likely by chance (1 against 5: one time in three, either way; 3
against 3: one time in ten)."""


@dataclass(frozen=True)
class Comparison:
    """A treatment configuration's final values against a baseline's (CHAC's against HAC's)."""

    difference: float
    """IQM(treatment) - IQM(baseline)."""
    interval: Interval
    p_improvement: float
    seeds_needed: int | None
    """Seeds per configuration for an 80% chance to decide the observed sign (None: over the grid)."""
    fewest_seeds: int = MIN_SEEDS_FOR_VERDICT
    """The fewer of the two configurations' seeds."""

    @property
    def verdict(self) -> str:
        return verdict_words(self.interval, self.fewest_seeds)


def verdict_words(interval: Interval, fewest_seeds: int) -> str:
    """A difference's interval in a verdict's words: better, worse or not decided (its sign), and
    not decided under :data:`MIN_SEEDS_FOR_VERDICT` seeds on either side."""
    if fewest_seeds < MIN_SEEDS_FOR_VERDICT:
        return f"not decided (under {MIN_SEEDS_FOR_VERDICT} seeds)"
    return {1: "better", -1: "worse", 0: "not decided"}[interval.sign]


def compare(
    treatment: Sequence[float] | np.ndarray, baseline: Sequence[float] | np.ndarray, seed: int = 0
) -> Comparison:
    x = np.asarray(treatment, dtype=np.float64).ravel()
    y = np.asarray(baseline, dtype=np.float64).ravel()
    return Comparison(
        difference=iqm(x) - iqm(y),
        interval=difference_interval(x, y, seed=seed),
        p_improvement=probability_of_improvement(x, y),
        # Resampling one run gives that run every time: no spread to simulate from.
        seeds_needed=seeds_for_power(x, y, seed=seed) if min(x.size, y.size) >= 2 else None,
        fewest_seeds=min(x.size, y.size),
    )


def bootstrap_coverage(n: int, trials: int = 2000, resamples: int = 1000, seed: int = 0) -> float:
    """How often the 95% percentile-bootstrap interval of the IQM of ``n`` runs holds the true
    value, for runs drawn from a normal distribution (whose IQM is its mean): about 0.75 at 3 runs,
    where the interval is the runs' range, and still short of 0.95 at 5 to 10."""
    rng = np.random.default_rng(seed)
    hits = 0
    chunk = max(1, 2_000_000 // (resamples * n))
    for start in range(0, trials, chunk):
        m = min(chunk, trials - start)
        x = rng.standard_normal((m, n))
        r = np.take_along_axis(x[:, None, :], rng.integers(0, n, size=(m, resamples, n)), axis=2)
        low, high = np.quantile(_iqm_last_axis(r), [0.025, 0.975], axis=1)
        hits += int(np.sum((low <= 0.0) & (high >= 0.0)))
    return hits / trials


def seed_pair_range_coverage(n: int, m: int) -> float:
    """How often the range of the differences between any of ``n`` treatment runs and any of
    ``m`` baseline runs (what a table shows under :data:`MIN_SEEDS_FOR_CI`) holds the true
    difference, for continuous runs whose distributions differ by a shift. It misses only when
    every shifted treatment run lies above every baseline run or below them all, two of the
    C(n + m, n) equally likely orders: 0.90 at 3 against 3 runs. Ties (runs at exactly 0 or 1)
    only raise it."""
    if n < 1 or m < 1:
        raise ValueError("coverage of no runs")
    return 1.0 - 2.0 / math.comb(n + m, n)
