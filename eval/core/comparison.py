"""Two or more runs compared unit by unit: paired differences to the first run, their intervals over
homes, verdicts. `eval.compare` is the command that reads runs' folders into `Run`s, prints the table and
draws the curves; the README's claims (eval.results.readme_tables) come from the same comparison of the
result files' episodes (`record_run`).

A run's units are keyed so that two runs pair unit by unit: ObjNav episodes by (habit, split, home, target,
tau, tau_f) when read from a run's rows, by (habit, split, home, episode index) from a result file; the
distributional protocol's objects by (habit, split, home, object). For each metric: every run's mean and,
for B, C, ... the paired difference to A (B - A) with its 95 % interval (eval.core.bootstrap: homes
resampled with all their units, the same resamples for every metric). The verdict: better or worse when
the interval excludes 0, in the metric's direction (higher SR, SPL, Rec@1, coverage; lower minFDE, TV, JS,
log-loss, Brier, path and steps), else not distinguishable at 95 %.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.core import bootstrap, metrics
from eval.core.records import DEFAULT_SPLIT

PROTOCOLS = {"objnav": "ObjNav", "distributional": "distributional"}
LOWER_IS_BETTER = ("minFDE", "TV", "JS", "LogLoss", "Brier", "path_length_m", "steps")
HIGHER_IS_BETTER = ("SR@", "mSR", "SPL@", "mSPL", "Rec@1", "Coverage")


class CompareError(ValueError):
    """Runs that cannot be read or paired; the message is one line."""


@dataclass
class Run:
    """A run's units as compare pairs them: key -> metric values, and each unit's home and habit."""

    label: str
    path: Path
    protocol: str
    units: dict[tuple, dict[str, float]]
    homes: dict[tuple, tuple]  # key -> (habit, home): the cluster the bootstrap resamples

    @property
    def habits(self) -> list[int]:
        return sorted({key[0] for key in self.units})

    @property
    def splits(self) -> list[str]:
        return sorted({key[1] for key in self.units})


def record_run(record: Mapping, label: str | None = None) -> Run:
    """The ObjNav run a result file holds (its `per_episode` record, `metrics.per_episode_record`), keyed by
    (habit, split, home, episode index): each episode's SR@K (K = 1..10), SPL@1/5/10, mSR and mSPL, from its
    found depth and its SPL at the find (`metrics.episode_scores`). A CompareError when the record holds no
    episodes."""
    episodes = record.get("per_episode") or {}
    if not episodes.get("index"):
        raise CompareError(f"the result of {label or record.get('method')} holds no per-episode record")
    habit, split = record.get("habit"), episodes.get("split", DEFAULT_SPLIT)
    keys = [(habit, split, home, i) for i, home in zip(episodes["index"], episodes["home_seed"])]
    units = {}
    for key, depth, spl_found in zip(keys, episodes["found_depth"], episodes["spl_found"]):
        within = {k: float(depth is not None and depth <= k) for k in range(1, 11)}
        units[key] = {
            **{f"SR@{k}": v for k, v in within.items()},
            **{f"SPL@{k}": within[k] * spl_found for k in (1, 5, 10)},
            **{c: v for c, v in metrics.episode_scores(depth, spl_found).items() if c != "SR@1"},
        }
    return Run(label or record["method"], Path(), "objnav", units, {key: (key[0], key[2]) for key in units})


def object_run(per_object: Mapping, habit: int, split: str, label: str) -> Run:
    """The distributional run a result file holds of one method (its `per_object` record: each object's home,
    name and values, eval.results.runs.per_object_record), keyed by (habit, split, home, object)."""
    names = [c for c in per_object if c not in ("home", "object")]
    keys = [(habit, split, home, name) for home, name in zip(per_object["home"], per_object["object"])]
    units = {key: {c: float(per_object[c][i]) for c in names} for i, key in enumerate(keys)}
    if len(units) != len(keys):
        raise CompareError(f"the result of {label} holds the same object twice")
    return Run(label, Path(), "distributional", units, {key: (key[0], key[2]) for key in units})


def pairing_error(a: Run, b: Run) -> str | None:
    """What keeps two runs from being paired unit by unit, in one line; None when they pair."""
    if a.protocol != b.protocol:
        return f"{a.label} is an {PROTOCOLS[a.protocol]} run, {b.label} a {PROTOCOLS[b.protocol]} one"
    for what, ours, theirs in (("habit", a.habits, b.habits), ("split", a.splits, b.splits)):
        if ours != theirs:
            return f"{a.label} is {what} {', '.join(map(str, ours))}, {b.label} {what} {', '.join(map(str, theirs))}"
    if a.units.keys() != b.units.keys():
        unit = "episodes" if a.protocol == "objnav" else "objects"
        common = len(a.units.keys() & b.units.keys())
        return f"{a.label} and {b.label} hold different {unit} ({len(a.units)} and {len(b.units)}, {common} in common)"
    return None


def direction(metric: str) -> int:
    """+1 where higher is better, -1 where lower is, 0 where neither (density)."""
    if metric.startswith(LOWER_IS_BETTER):
        return -1
    return 1 if metric.startswith(HIGHER_IS_BETTER) else 0


def verdict(metric: str, bounds: tuple[float, float]) -> str:
    """better / worse when the interval of B - A excludes 0 (in the metric's direction), else not distinguishable."""
    low, high = bounds
    if low <= 0 <= high:
        return "not distinguishable at 95 %"
    sign = direction(metric) * (1 if low > 0 else -1)
    return {1: "better", -1: "worse", 0: "higher" if low > 0 else "lower"}[sign]


@dataclass
class Comparison:
    """The runs' means and intervals per metric, and each later run's paired difference to the first."""

    runs: list[Run]
    metrics: list[str]
    means: list[dict[str, float]]  # per run
    bounds: list[dict[str, tuple[float, float]]]
    differences: list[dict[str, float]]  # per later run: B - A
    difference_bounds: list[dict[str, tuple[float, float]]]
    method: dict  # bootstrap.describe
    homes: int
    fewest_homes: int  # in a habit


def compare(runs: list[Run], resamples: int = bootstrap.RESAMPLES, seed: int = bootstrap.SEED) -> Comparison:
    """Every run against the first, unit by unit; a CompareError (one line) for runs that do not pair."""
    if len(runs) < 2:
        raise CompareError("give at least two runs: RUN_A RUN_B [RUN_C ...]")
    first = runs[0]
    for other in runs[1:]:
        if problem := pairing_error(first, other):
            raise CompareError(f"cannot pair the runs: {problem}")
    keys = sorted(first.units)
    names = [c for c in first.units[keys[0]] if all(c in run.units[keys[0]] for run in runs)]
    homes = [first.homes[k] for k in keys]
    strata = [first.homes[k][0] for k in keys]
    fewest = min(Counter(habit for habit, _ in set(homes)).values())
    if fewest < 2:
        raise CompareError(f"a habit of the runs has {fewest} home; a bootstrap over homes needs at least 2 a habit")

    def columns(values) -> dict[str, np.ndarray]:
        return {c: np.array([values(k, c) for k in keys]) for c in names}

    def summary(cols):
        return bootstrap.home_means(cols, homes, strata), bootstrap.home_intervals(cols, homes, strata, resamples, seed)

    means, bounds, differences, difference_bounds = [], [], [], []
    for run in runs:
        mean, bound = summary(columns(lambda k, c: run.units[k][c]))
        means.append(mean)
        bounds.append(bound)
    for run in runs[1:]:
        mean, bound = summary(columns(lambda k, c: run.units[k][c] - first.units[k][c]))
        differences.append(mean)
        difference_bounds.append(bound)
    return Comparison(
        runs,
        names,
        means,
        bounds,
        differences,
        difference_bounds,
        bootstrap.describe(resamples, seed),
        len(set(homes)),
        fewest,
    )
