"""Confidence intervals of a run's means by a bootstrap over homes, and of paired differences between runs.

The units of a protocol (ObjNav's episodes, the distributional protocol's objects, receptacle accuracy's
queries) are correlated within a home, so the homes are what is resampled (a cluster bootstrap): a
resample draws H homes with replacement from the H evaluated ones and takes all the units of each drawn
home, as often as it is drawn. A column's statistic is the mean over the units of the resample,

    mean* = sum_{j=1..H} S[h*_j] / sum_{j=1..H} n[h*_j],

with S[h] the sum of the column over home h's units and n[h] their number; on the evaluated homes it is
the run's mean. With strata (the habits of a run over several), homes are resampled within each stratum
and the statistic is the mean over the strata of their means, as the run's summary averages its habits.
The interval is the percentile interval of the resampled statistics (`scipy.stats.bootstrap`, method
"percentile", the homes' indices as the resampled data), from a numpy Generator seeded with `seed`: the
same units give the same interval. A paired difference of two runs is the same statistic over the
per-unit differences b_i - a_i, the units of one home resampled together.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import numpy as np
from scipy import stats

RESAMPLES = 2000
SEED = 0
LEVEL = 0.95


def describe(resamples: int = RESAMPLES, seed: int = SEED, level: float = LEVEL) -> dict:
    """How an interval was made, as result files record it."""
    return {"interval": f"{level:.0%} percentile bootstrap over homes", "resamples": resamples, "seed": seed}


def _home_sums(
    columns: Mapping[str, Sequence[float]], homes: Sequence[Hashable], strata: Sequence[Hashable] | None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per stratum: (per-home sums of every column [H, m], per-home unit counts [H])."""
    values = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
    if values.shape[0] != len(homes) or (strata is not None and len(strata) != len(homes)):
        raise ValueError(f"{values.shape[0]} values, {len(homes)} homes and strata of another length; give one a unit")
    if not np.all(np.isfinite(values)):
        raise ValueError("the values contain NaN or inf; a mean over units needs finite values")
    groups: dict[Hashable, dict[Hashable, list[int]]] = {}
    for i, home in enumerate(homes):
        groups.setdefault(None if strata is None else strata[i], {}).setdefault(home, []).append(i)
    return [
        (
            np.array([values[units].sum(axis=0) for units in by_home.values()]),
            np.array([len(u) for u in by_home.values()]),
        )
        for by_home in groups.values()
    ]


def _statistic(per_stratum: list[tuple[np.ndarray, np.ndarray]]):
    """The resampled means: for each stratum's home indices [..., H], the mean over the strata of the
    units' mean, every column at once ([m, ...], the layout scipy.stats.bootstrap expects)."""

    def means(*indices, axis=-1):
        each = [
            sums[idx].sum(axis=-2) / counts[idx].sum(axis=-1)[..., None]
            for (sums, counts), idx in zip(per_stratum, indices)
        ]
        return np.moveaxis(np.mean(each, axis=0), -1, 0)

    return means


def home_means(
    columns: Mapping[str, Sequence[float]], homes: Sequence[Hashable], strata: Sequence[Hashable] | None = None
) -> dict[str, float]:
    """Each column's mean over the units (with strata, the mean over the strata of their means): the
    statistic the intervals are of, on the evaluated homes."""
    per_stratum = _home_sums(columns, homes, strata)
    means = _statistic(per_stratum)(*(np.arange(len(counts)) for _, counts in per_stratum))
    return dict(zip(columns, map(float, means)))


def home_intervals(
    columns: Mapping[str, Sequence[float]],
    homes: Sequence[Hashable],
    strata: Sequence[Hashable] | None = None,
    resamples: int = RESAMPLES,
    seed: int = SEED,
    level: float = LEVEL,
) -> dict[str, tuple[float, float]] | None:
    """The `level` percentile interval of each column's mean by the bootstrap over homes (module docstring).

    columns: name -> one value per unit; homes: each unit's home (any hashable label); strata: each
    unit's stratum (the habit), or None for one. None when a stratum has fewer than 2 homes, where a
    bootstrap over homes says nothing of the spread between homes.
    """
    per_stratum = _home_sums(columns, homes, strata)
    if min(len(counts) for _, counts in per_stratum) < 2:
        return None
    result = stats.bootstrap(
        tuple(np.arange(len(counts)) for _, counts in per_stratum),
        _statistic(per_stratum),
        n_resamples=resamples,
        confidence_level=level,
        method="percentile",
        vectorized=True,
        paired=False,
        rng=np.random.default_rng(seed),
    )
    low, high = np.atleast_1d(result.confidence_interval.low), np.atleast_1d(result.confidence_interval.high)
    return {name: (float(lo), float(hi)) for name, lo, hi in zip(columns, low, high)}


def interval_record(
    columns: Mapping[str, Sequence[float]],
    homes: Sequence[Hashable],
    strata: Sequence[Hashable] | None = None,
    resamples: int = RESAMPLES,
    seed: int = SEED,
    level: float = LEVEL,
) -> dict:
    """The intervals as a result file records them: how they were made (`describe`), the number of homes
    and each column's [low, high] (6 decimals), or "bounds": null under 2 homes a stratum."""
    bounds = home_intervals(columns, homes, strata, resamples, seed, level)
    return {
        **describe(resamples, seed, level),
        "homes": len(set(zip(homes, strata)) if strata is not None else set(homes)),
        "bounds": None if bounds is None else {name: [round(lo, 6), round(hi, 6)] for name, (lo, hi) in bounds.items()},
    }
