"""Metrics of the FlowMaps appendix: point prediction, distribution shape, object navigation.

Pure functions over numpy arrays; definitions follow `docs/reference/models.md` ("Metrics"). Distances are
in metres, the floor plane is (x, y), rates are fractions in [0, 1].
"""

from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import rel_entr

from eval.core.protocol import STEP_BUDGET
from eval.core.records import DEFAULT_SPLIT, split_of

# A histogram's total mass may differ from 1 by rounding; more than this is a caller's mistake.
_MASS_TOLERANCE = 1e-6


def _points(name: str, values, min_width: int, max_width: int | None = None) -> np.ndarray:
    """`values` as a finite float array [N, d] with N >= 1 and min_width <= d <= max_width."""
    points = np.asarray(values, dtype=float)
    widest = np.inf if max_width is None else max_width
    if points.ndim != 2 or points.shape[0] == 0 or not min_width <= points.shape[1] <= widest:
        width = f">= {min_width}" if max_width is None else f"in [{min_width}, {max_width}]"
        raise ValueError(f"{name} must have shape [N, d] with N >= 1 and d {width}, got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} contains NaN or inf; drop those rows first")
    return points


def _point(name: str, values, min_width: int, max_width: int) -> np.ndarray:
    """`values` as a finite float vector [d] with min_width <= d <= max_width."""
    point = np.asarray(values, dtype=float)
    if point.ndim != 1 or not min_width <= point.shape[0] <= max_width:
        raise ValueError(f"{name} must have shape [d] with d in [{min_width}, {max_width}], got {point.shape}")
    if not np.all(np.isfinite(point)):
        raise ValueError(f"{name} contains NaN or inf")
    return point


# ----------------------------------------------------------------------------------------------
# Point prediction


def receptacle_log_loss(masses: dict[int, float], truth: int) -> float:
    """-ln of the belief's mass on the true receptacle (nats); inf when it has none."""
    mass = masses.get(int(truth), 0.0)
    return float(-np.log(mass)) if mass > 0 else float("inf")


def receptacle_brier(masses: dict[int, float], truth: int) -> float:
    """Brier score of a belief over receptacles: sum over receptacles of (mass - [is the true one])^2."""
    return float(sum(m * m for r, m in masses.items() if r != int(truth)) + (1.0 - masses.get(int(truth), 0.0)) ** 2)


def belief_scores(beliefs: Iterable[tuple[Mapping[int, float], int]]) -> dict[str, float]:
    """Mean log-loss and Brier score over (belief, true receptacle) pairs, the belief a mass per receptacle;
    {} when there are none."""
    pairs = list(beliefs)
    if not pairs:
        return {}
    return {
        "LogLoss": float(np.mean([receptacle_log_loss(m, t) for m, t in pairs])),
        "Brier": float(np.mean([receptacle_brier(m, t) for m, t in pairs])),
    }


def min_fde(samples, truth) -> float:
    """minFDE@K = min_k ||s_k - g||_2 in 3-D, for samples s [K, 3] and ground-truth centre g [3]."""
    samples = _points("samples", samples, 3, 3)
    truth = _point("truth", truth, 3, 3)
    return float(np.min(np.linalg.norm(samples - truth, axis=1)))


def recall_at_1(samples, truth, radius: float = 1.0) -> float:
    """Rec@1 = 1[min_k ||s_k[:2] - g[:2]||_2 <= radius]: best-of-K hit on the floor plane.

    samples [K, 2 or 3], truth [2 or 3]; only (x, y) is used. Returns 1.0 or 0.0.
    """
    samples = _points("samples", samples, 2, 3)
    truth = _point("truth", truth, 2, 3)
    if radius <= 0:
        raise ValueError(f"radius must be positive, got {radius}")
    floor_distances = np.linalg.norm(samples[:, :2] - truth[:2], axis=1)
    return float(np.min(floor_distances) <= radius)


def paired_difference(a: Mapping[Hashable, float], b: Mapping[Hashable, float]) -> tuple[np.ndarray, float, float]:
    """Per-key differences d_i = a_i - b_i over the n >= 2 keys both have, their mean and its standard
    error sd(d, ddof=1) / sqrt(n): how far apart two runs are on the same queries or episodes."""
    keys = sorted(set(a) & set(b))
    if len(keys) < 2:
        raise ValueError(f"{len(keys)} keys in common; need at least 2")
    diff = np.array([a[k] - b[k] for k in keys], dtype=float)
    return diff, float(diff.mean()), float(diff.std(ddof=1) / np.sqrt(len(keys)))


def paired_min_fde(a: Mapping[Hashable, float], b: Mapping[Hashable, float]) -> dict[str, float]:
    """The paired per-object difference of two methods' minFDE@K, over the objects both have.

    a, b: object key (e.g. (habit, home, object)) -> that method's minFDE. With d_i = a_i - b_i over the
    n >= 2 common keys: {"objects": n, "a_minus_b_mean": mean d, "standard_error": sd(d, ddof=1) / sqrt(n),
    "a_better_share": fraction of d_i < 0}, rounded to 4, 4 and 3 decimals.
    """
    diff, mean, error = paired_difference(a, b)
    return {
        "objects": len(diff),
        "a_minus_b_mean": round(mean, 4),
        "standard_error": round(error, 4),
        "a_better_share": round(float((diff < 0).mean()), 3),
    }


# ----------------------------------------------------------------------------------------------
# Distribution shape


def density_coverage(real, fake, k: int = 5, min_radius: float = 0.5) -> tuple[float, float]:
    """Density and coverage of Naeem et al. (2020) with the FlowMaps radius floor.

    For real points x_i (i = 1..N) and fake points y_j (j = 1..M):
        r_i      = max(distance from x_i to its k-th nearest other real point, min_radius)
        density  = 1/(kM) sum_j sum_i 1[||y_j - x_i|| < r_i]
        coverage = 1/N   sum_i 1[min_j ||x_i - y_j|| < r_i]
    Inequalities are strict, as in the reference `prdc` package (which has no floor:
    min_radius = 0 reproduces it). Density is not bounded by 1 (its expectation is 1 when fake and
    real share a distribution and no radius is floored); coverage is in [0, 1]. Needs N > k, since r_i needs k
    other real points; raises otherwise.
    """
    real = _points("real", real, 1)
    fake = _points("fake", fake, real.shape[1], real.shape[1])
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if real.shape[0] <= k:
        raise ValueError(
            f"density_coverage needs more than k={k} real points, got {real.shape[0]}; "
            "pool more queries into the real cloud or pass a smaller k"
        )
    if min_radius < 0:
        raise ValueError(f"min_radius must be >= 0, got {min_radius}")

    # The k + 1 nearest real points of x_i include x_i itself (distance 0), so the last is the k-th
    # nearest other point. Distances are recomputed below with one formula so that ties (a fake point
    # on top of a real one) are decided identically for r_i and for ||y_j - x_i||.
    _, neighbours = cKDTree(real).query(real, k=k + 1)
    radii = np.linalg.norm(real[neighbours[:, k]] - real, axis=1)
    radii = np.maximum(radii, min_radius)

    # The tree's inclusive search on slightly inflated radii gives candidates; the strict test is exact.
    candidates = cKDTree(fake).query_ball_point(real, r=radii * (1 + 1e-9) + 1e-12)
    real_index = np.repeat(np.arange(real.shape[0]), [len(c) for c in candidates])
    fake_index = np.fromiter((j for c in candidates for j in c), dtype=int, count=real_index.size)
    inside = np.linalg.norm(fake[fake_index] - real[real_index], axis=1) < radii[real_index]
    fakes_inside_ball = np.bincount(real_index[inside], minlength=real.shape[0])

    density = fakes_inside_ball.sum() / (k * fake.shape[0])
    coverage = np.mean(fakes_inside_ball > 0)
    return float(density), float(coverage)


def floor_histograms(
    a,
    b,
    cell: float = 0.5,
    bounds: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised histograms (p, q) of two clouds' (x, y) on one shared floor grid.

    Cells are the world-aligned squares [i*cell, (i+1)*cell) x [j*cell, (j+1)*cell). The grid spans
    the cells touched by either cloud, or with `bounds` = ((x_min, x_max), (y_min, y_max)) (the
    `range` convention of numpy.histogram2d) the cells that tile those bounds, so that grids of
    different queries share one shape; points on the upper bound fall in the last cell and points
    outside the bounds raise. a [N, >=2], b [M, >=2]; p, q have shape [n_x, n_y] and each sums to 1.
    """
    a = _points("a", a, 2)[:, :2]
    b = _points("b", b, 2)[:, :2]
    if cell <= 0:
        raise ValueError(f"cell must be positive, got {cell}")
    cells_a = np.floor(a / cell).astype(np.int64)
    cells_b = np.floor(b / cell).astype(np.int64)
    if bounds is None:
        first_cell = np.minimum(cells_a.min(axis=0), cells_b.min(axis=0))
        last_cell = np.maximum(cells_a.max(axis=0), cells_b.max(axis=0))
    else:
        bounds = np.asarray(bounds, dtype=float)
        if bounds.shape != (2, 2) or np.any(bounds[:, 1] < bounds[:, 0]):
            raise ValueError(f"bounds must be ((x_min, x_max), (y_min, y_max)) with min <= max, got {bounds.tolist()}")
        for name, points in (("a", a), ("b", b)):
            if np.any(points < bounds[:, 0]) or np.any(points > bounds[:, 1]):
                raise ValueError(f"{name} has points outside bounds {bounds.tolist()}; widen them")
        first_cell = np.floor(bounds[:, 0] / cell).astype(np.int64)
        last_cell = np.maximum(np.ceil(bounds[:, 1] / cell).astype(np.int64) - 1, first_cell)
        # A point on the upper bound belongs to the last cell, as in numpy.histogram2d.
        cells_a = np.minimum(cells_a, last_cell)
        cells_b = np.minimum(cells_b, last_cell)
    shape = tuple(int(n) for n in last_cell - first_cell + 1)

    def normalised_counts(cells: np.ndarray) -> np.ndarray:
        flat = np.ravel_multi_index(tuple((cells - first_cell).T), shape)
        counts = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
        return counts / cells.shape[0]

    return normalised_counts(cells_a), normalised_counts(cells_b)


def _distributions(p, q) -> tuple[np.ndarray, np.ndarray]:
    """p and q as float arrays of one shape, non-negative, each summing to 1."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if p.shape != q.shape:
        raise ValueError(f"p and q must have the same shape, got {p.shape} and {q.shape}")
    for name, mass in (("p", p), ("q", q)):
        if np.any(mass < 0) or not np.all(np.isfinite(mass)):
            raise ValueError(f"{name} must be finite and non-negative")
        if abs(mass.sum() - 1.0) > _MASS_TOLERANCE:
            raise ValueError(f"{name} sums to {mass.sum():.6g}, not 1; normalise it (floor_histograms does)")
    return p, q


def total_variation(p, q) -> float:
    """TV(p, q) = 1/2 sum |p - q|, in [0, 1], for distributions over the same cells."""
    p, q = _distributions(p, q)
    return float(0.5 * np.abs(p - q).sum())


def jensen_shannon(p, q) -> float:
    """JS(p, q) = 1/2 KL(p || m) + 1/2 KL(q || m), m = (p + q)/2, in nats: in [0, ln 2].

    This is the divergence, the square of scipy.spatial.distance.jensenshannon(p, q) (a distance).
    """
    p, q = _distributions(p, q)
    mixture = 0.5 * (p + q)
    divergence = 0.5 * rel_entr(p, mixture).sum() + 0.5 * rel_entr(q, mixture).sum()
    # Rounding can step a hair outside the mathematical range (e.g. above ln 2 for disjoint p, q).
    return float(np.clip(divergence, 0.0, np.log(2.0)))


# ----------------------------------------------------------------------------------------------
# Object navigation


def spl(success: bool, shortest: float, travelled: float) -> float:
    """Success weighted by path length (Anderson et al. 2018): S * l / max(p, l).

    l is the shortest navigable path from the start to success, p the length travelled. An agent
    that succeeds without moving where no move was needed (l = p = 0) scores S.
    """
    if shortest < 0 or travelled < 0:
        raise ValueError(f"path lengths must be >= 0, got shortest={shortest}, travelled={travelled}")
    if not success:
        return 0.0
    longest = max(travelled, shortest)
    return 1.0 if longest == 0 else float(shortest / longest)


@dataclass(frozen=True)
class EpisodeOutcome:
    """What an ObjNav episode leaves for the metrics.

    found_depth: rank (1-based) of the goal at which the agent came within 1.25 m of the target and
        observed it; None when no visited goal did (modes exhausted or step budget spent).
    shortest_path: shortest navigable path length (m) from the start to a success position.
    path_length: length travelled (m). The episode ends when the target is found, so for a success
        this is the length up to success.
    steps: control steps used (at most the step budget).
    """

    found_depth: int | None
    shortest_path: float
    path_length: float
    steps: int

    def __post_init__(self):
        if self.found_depth is not None and self.found_depth < 1:
            raise ValueError(f"found_depth is 1-based or None, got {self.found_depth}")
        if self.shortest_path < 0 or self.path_length < 0:
            raise ValueError(
                f"path lengths must be >= 0, got shortest_path={self.shortest_path}, path_length={self.path_length}"
            )
        if self.steps < 0:
            raise ValueError(f"steps must be >= 0, got {self.steps}")

    def succeeded_within(self, depth: int) -> bool:
        """Whether one of the first `depth` goals found the target."""
        return self.found_depth is not None and self.found_depth <= depth


def _check_depth(depth: int) -> None:
    if depth < 1:
        raise ValueError(f"depth K must be >= 1, got {depth}")


def _check_nonempty(name: str, values: Sequence) -> None:
    if len(values) == 0:
        raise ValueError(f"{name} is empty; a rate needs at least one episode")


def success_at_k(found_depths: Sequence[int | None], k: int) -> float:
    """SR@K = fraction of episodes with found depth d <= K (None: never found)."""
    _check_depth(k)
    _check_nonempty("found_depths", found_depths)
    return float(np.mean([d is not None and d <= k for d in found_depths]))


def spl_at_k(episodes: Sequence[EpisodeOutcome], k: int) -> float:
    """SPL@K = mean over episodes of spl(d <= K, shortest_path, path_length).

    An episode found at depth d <= K scores l / max(p, l) with p the length travelled up to success;
    an episode found deeper than K, or never, scores 0 at K.
    """
    _check_depth(k)
    _check_nonempty("episodes", episodes)
    return float(np.mean([spl(e.succeeded_within(k), e.shortest_path, e.path_length) for e in episodes]))


def msr(found_depths: Sequence[int | None], max_depth: int = 10) -> float:
    """mSR = 1/K_max sum_{K=1..K_max} SR@K, the area under the success-versus-depth curve."""
    _check_depth(max_depth)
    return float(np.mean([success_at_k(found_depths, k) for k in range(1, max_depth + 1)]))


def mspl(episodes: Sequence[EpisodeOutcome], max_depth: int = 10) -> float:
    """mSPL = 1/K_max sum_{K=1..K_max} SPL@K."""
    _check_depth(max_depth)
    return float(np.mean([spl_at_k(episodes, k) for k in range(1, max_depth + 1)]))


def episode_scores(found_depth: int | None, spl_found: float, max_depth: int = 10) -> dict[str, float]:
    """One episode's share of SR@1, mSR and mSPL: their means over a run's episodes are the run's
    rates, so two runs on the same episodes can be compared episode by episode (paired).

    found_depth: as in `EpisodeOutcome`; spl_found: the episode's SPL had it succeeded,
    spl(True, shortest_path, path_length). Found at depth d <= K_max, an episode counts in SR@K for
    the K_max - d + 1 depths K >= d, so its mSR share is (K_max - d + 1) / K_max and its mSPL share
    that times spl_found.
    """
    _check_depth(max_depth)
    d = found_depth
    share = 0.0 if d is None or d > max_depth else (max_depth - d + 1) / max_depth
    return {"SR@1": float(d == 1), "mSR": share, "mSPL": share * spl_found}


def per_episode_record(rows: Iterable[Mapping]) -> dict:
    """A run's episodes (episodes.jsonl rows, any order) as what pairs them with another run's: the split,
    and in episode order the index, the home, the found depth (None: not found) and SPL at the find
    (rounded to 4 decimals). A ValueError when the rows are of more than one split."""
    rows = sorted(rows, key=lambda r: r["index"])
    splits = sorted({split_of(r) for r in rows})
    if len(splits) > 1:
        raise ValueError(f"the rows are of the {' and '.join(splits)} splits; one run's rows are of one")
    return {
        "split": splits[0] if splits else DEFAULT_SPLIT,
        "index": [r["index"] for r in rows],
        "home_seed": [r["home_seed"] for r in rows],
        "found_depth": [r["found_depth"] for r in rows],
        "spl_found": [round(spl(True, r["shortest_path"], r["path_length"]), 4) for r in rows],
    }


def paired_episodes(a: Mapping, b: Mapping, column: str) -> tuple[np.ndarray, float, float]:
    """Two runs' `per_episode_record`s paired by episode index on one of `episode_scores`' columns
    (SR@1, mSR, mSPL): `paired_difference` of their per-episode scores, a minus b. Runs of two splits, or
    whose episodes of one index are in two homes (runs on other homes), do not pair: a ValueError says
    so (a record without a split is minival's; one without homes is not checked for them)."""
    if split_of(a) != split_of(b):
        raise ValueError(f"a run on the {split_of(a)} split and one on the {split_of(b)} split do not pair")
    if "home_seed" in a and "home_seed" in b:
        homes_a, homes_b = dict(zip(a["index"], a["home_seed"])), dict(zip(b["index"], b["home_seed"]))
        clash = next((i for i in sorted(homes_a.keys() & homes_b.keys()) if homes_a[i] != homes_b[i]), None)
        if clash is not None:
            raise ValueError(
                f"episode {clash} is in home {homes_a[clash]} of one run and {homes_b[clash]} of the other: "
                "runs on other homes do not pair"
            )

    def scores(record: Mapping[str, Sequence]) -> dict:
        return {
            i: episode_scores(d, s)[column]
            for i, d, s in zip(record["index"], record["found_depth"], record["spl_found"])
        }

    return paired_difference(scores(a), scores(b))


def objnav_summary(outcomes: Sequence[EpisodeOutcome]) -> dict[str, float]:
    """The paper's ObjNav columns: SR@1/5/10, mSR, SPL@1/5/10, mSPL, mean path (m), mean steps.

    Rates are fractions; means of path length and steps are over all episodes.
    """
    _check_nonempty("outcomes", outcomes)
    found_depths = [o.found_depth for o in outcomes]
    summary: dict[str, float] = {"episodes": len(outcomes)}
    for k in (1, 5, 10):
        summary[f"SR@{k}"] = success_at_k(found_depths, k)
    summary["mSR"] = msr(found_depths)
    for k in (1, 5, 10):
        summary[f"SPL@{k}"] = spl_at_k(outcomes, k)
    summary["mSPL"] = mspl(outcomes)
    summary["path_length_m"] = float(np.mean([o.path_length for o in outcomes]))
    summary["steps"] = float(np.mean([o.steps for o in outcomes]))
    return summary


def episode_columns(
    outcomes: Sequence[EpisodeOutcome], depths: Iterable[int] = (1, 5, 10), max_depth: int = 10
) -> dict[str, np.ndarray]:
    """Each episode's share of the `objnav_summary` columns (SR@K and SPL@K for K in `depths`): a column's
    mean over the episodes is the run's value, so the episodes can be resampled (eval.core.bootstrap) or
    paired with another run's. Found at depth d, an episode counts 1 in SR@K for K >= d and spl_found in
    SPL@K, (K_max - d + 1) / K_max in mSR (`episode_scores`) and that times spl_found in mSPL."""
    _check_nonempty("outcomes", outcomes)
    depth = np.array([np.inf if o.found_depth is None else o.found_depth for o in outcomes], dtype=float)
    spl_found = np.array([spl(True, o.shortest_path, o.path_length) for o in outcomes])
    within = depth[:, None] <= np.arange(1, max_depth + 1)  # [episodes, K_max]: found within the first K goals
    depths = list(depths)
    columns = {f"SR@{k}": (depth <= k).astype(float) for k in depths}
    columns["mSR"] = within.mean(axis=1)
    columns |= {f"SPL@{k}": (depth <= k) * spl_found for k in depths}
    columns["mSPL"] = within.mean(axis=1) * spl_found
    columns["path_length_m"] = np.array([o.path_length for o in outcomes], dtype=float)
    columns["steps"] = np.array([o.steps for o in outcomes], dtype=float)
    return columns


def outcomes_of(rows) -> list[EpisodeOutcome]:
    """The outcomes of ObjNav episode rows (`eval.core.records.EpisodeResult.to_row`)."""
    return [EpisodeOutcome(r["found_depth"], r["shortest_path"], r["path_length"], r["steps"]) for r in rows]


def ticks_to_find(rows: list[dict]) -> dict:
    """Control ticks to find the target: the mean over the episodes that found it, and over all with a
    failure counted at the step budget (a lower bound of the expected time to find)."""
    found = [r["steps"] for r in rows if r["found_depth"] is not None]
    return {
        "found_mean": float(np.mean(found)) if found else None,
        "censored_mean": float(np.mean([r["steps"] if r["found_depth"] is not None else STEP_BUDGET for r in rows])),
    }
