"""Aggregate statistics over runs, following rliable (Agarwal et al., NeurIPS 2021).

* **IQM** — interquartile mean: the mean of the middle 50 % of the scores, after cutting
  ``floor(0.25 n)`` from each end (``scipy.stats.trim_mean(x, 0.25)``).  Robust to up to a
  quarter of failed runs, which score ``inf`` here (errors are lower-is-better).
* **Stratified bootstrap CI** — resample the runs (seeds) with replacement independently
  within each task, recompute the aggregate over all tasks, repeat; the 95 % interval is the
  2.5/97.5 percentile of the replicates (``inverted_cdf``, so ``inf`` replicates stay ``inf``).
* **Probability of improvement** P(X < Y) of method X over reference Y: per task the
  Mann-Whitney statistic — the fraction of run pairs in which X scores lower, ties counting
  one half — averaged over tasks, with the same stratified bootstrap.
* **Normalised scores** for aggregating across tasks whose raw scores live on different
  scales (rliable normalises per task before aggregating): :func:`normalised_ranks` scores
  every run by its rank among all runs of the compared methods on its task, scaled to
  [0, 1] — the fraction of the task's other runs that are better, ties counting one half
  (0: best run, 1: worst; failed runs, ``inf``, tie for last).  It needs no reference
  policy and no knowledge of the metric's scale, so it applies to every lower-is-better
  metric the same way.

Everything is vectorised over bootstrap replicates (processed in chunks to bound memory) and
seeded, so reports are reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats as sps

__all__ = ["iqm", "median_iqr", "mean_ci", "bootstrap_ci", "probability_of_improvement", "normalised_ranks",
           "DEFAULT_REPS"]

DEFAULT_REPS = 2000
_CHUNK_ELEMENTS = 4_000_000


def iqm(scores, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean along ``axis`` (``inf`` stays ``inf``)."""
    x = np.sort(np.asarray(scores, dtype=float), axis=axis)
    n = x.shape[axis]
    if n == 0:
        raise ValueError("IQM of an empty sample")
    cut = int(0.25 * n)
    middle = np.take(x, np.arange(cut, n - cut), axis=axis)
    with np.errstate(invalid="ignore"):
        out = middle.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def median_iqr(scores) -> tuple[float, float, float]:
    """(median, 25th, 75th percentile); ``inf`` scores take part as the largest values."""
    x = np.asarray(scores, dtype=float)
    q25, med, q75 = np.quantile(x, [0.25, 0.5, 0.75], method="inverted_cdf" if np.isinf(x).any() else "linear")
    return float(med), float(q25), float(q75)


def mean_ci(scores, level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (0 for one run)."""
    x = np.asarray(scores, dtype=float)
    mean = float(x.mean())
    if len(x) < 2 or not np.isfinite(x).all():
        return mean, (0.0 if len(x) < 2 else math.inf)
    half = sps.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return mean, float(half)


def normalised_ranks(groups: Sequence) -> list[np.ndarray]:
    """Scores of several methods on one task as normalised ranks in [0, 1] (lower is better).

    Parameters
    ----------
    groups : sequence of array_like
        The run scores of each method on the task.

    Returns
    -------
    list of ndarray
        Per group, each run's fraction of the other runs (of all groups) that score lower,
        ties counting one half; all zeros when there is a single run.
    """
    arrays = [np.asarray(g, dtype=float).ravel() for g in groups]
    pooled = np.concatenate(arrays) if arrays else np.zeros(0)
    if np.isnan(pooled).any():
        raise ValueError("scores must not be NaN (failed runs score inf)")
    n = len(pooled)
    scaled = (sps.rankdata(pooled) - 1) / max(n - 1, 1)   # average ranks 1..n -> [0, 1]
    return np.split(scaled, np.cumsum([len(a) for a in arrays])[:-1])


def _replicates(strata: Sequence[np.ndarray], statistic: Callable[[list[np.ndarray]], np.ndarray],
                reps: int, rng: np.random.Generator) -> np.ndarray:
    """``statistic`` of ``reps`` stratified resamples (each stratum resampled on its own)."""
    total = sum(len(s) for s in strata)
    chunk = max(1, _CHUNK_ELEMENTS // max(total, 1))
    out = []
    for start in range(0, reps, chunk):
        r = min(chunk, reps - start)
        samples = [s[rng.integers(0, len(s), size=(r, len(s)))] for s in strata]
        out.append(statistic(samples))
    return np.concatenate(out)


def bootstrap_ci(strata: Sequence, *, aggregate: Callable = iqm, reps: int = DEFAULT_REPS,
                 level: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """Point estimate and stratified-bootstrap CI of ``aggregate`` over all strata pooled.

    Parameters
    ----------
    strata : sequence of array_like
        One array of run scores per task (lengths may differ).
    aggregate : callable
        ``aggregate(x, axis=-1)``, e.g. :func:`iqm` or ``np.median``.

    Returns
    -------
    (estimate, low, high)
    """
    strata = [np.asarray(s, dtype=float).ravel() for s in strata]
    if not strata or any(len(s) == 0 for s in strata):
        raise ValueError("every stratum needs at least one score")
    estimate = float(aggregate(np.concatenate(strata), axis=-1))
    reps_values = _replicates(strata, lambda samples: aggregate(np.concatenate(samples, axis=1), axis=-1),
                              reps, np.random.default_rng(seed))
    low, high = np.quantile(reps_values, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return estimate, float(low), float(high)


def _p_lower(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X < Y) + P(X = Y)/2 per row of x (r, n) and y (r, m), via ranks (Mann-Whitney U)."""
    n, m = x.shape[-1], y.shape[-1]
    ranks = sps.rankdata(np.concatenate([x, y], axis=-1), axis=-1)  # ties get average ranks
    u_y = ranks[..., n:].sum(axis=-1) - m * (m + 1) / 2  # pairs with y > x, ties one half
    return u_y / (n * m)


def probability_of_improvement(x_strata: Sequence, y_strata: Sequence, *, reps: int = DEFAULT_REPS,
                               level: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """P(X < Y) averaged over tasks (lower scores are better), with a stratified bootstrap CI.

    Parameters
    ----------
    x_strata, y_strata : sequence of array_like
        Scores of X and of the reference Y, one array per task, same task order.

    Returns
    -------
    (estimate, low, high)
    """
    xs = [np.asarray(s, dtype=float).ravel() for s in x_strata]
    ys = [np.asarray(s, dtype=float).ravel() for s in y_strata]
    if len(xs) != len(ys) or not xs or any(len(s) == 0 for s in xs + ys):
        raise ValueError("x and y need scores on the same, non-empty list of tasks")
    k = len(xs)
    estimate = float(np.mean([_p_lower(x[None], y[None])[0] for x, y in zip(xs, ys)]))

    def statistic(samples: list[np.ndarray]) -> np.ndarray:
        return np.mean([_p_lower(samples[i], samples[k + i]) for i in range(k)], axis=0)

    values = _replicates(xs + ys, statistic, reps, np.random.default_rng(seed))
    low, high = np.quantile(values, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return estimate, float(low), float(high)
