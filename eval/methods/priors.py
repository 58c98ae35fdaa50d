"""Receptacle-level priors: FreqPrior (class co-occurrence table) and the exact OraclePosterior."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from sim import catalog
from sim.dataset import load_freq_prior
from sim.homespec import fits_on_surface
from sim.placement import sample_on_receptacle
from sim.posterior import posterior

import numpy as np

from eval.core.protocol import NUM_GOAL_SAMPLES, Belief, Query
from eval.methods.base import Method, Prediction, ReceptacleMethod, receptacle_goals
from eval.methods.registry import BuildContext, register


class FreqPrior(ReceptacleMethod):
    """P(r | l_q) from the train split, restricted to the classes in the scene; an instance uniformly."""

    name = "freqprior"

    def __init__(self, data: Path, habit: int, shipped: Path | Sequence[Path] = Path("checkpoints")):
        """The table from the data set, else the copy shipped beside the checkpoints (the first of the
        `shipped` roots that has <root>/habit<h>/freq_prior.json)."""
        roots = [shipped] if isinstance(shipped, (str, Path)) else list(shipped)
        tables = [Path(root) / f"habit{habit}" / "freq_prior.json" for root in roots]
        try:
            self.table = load_freq_prior(data, habit)
            self.checkpoints = (Path(data) / f"habit{habit}" / "freq_prior.json",)
        except FileNotFoundError:
            shipped_table = next((table for table in tables if table.is_file()), None)
            if shipped_table is None:
                raise
            self.table = np.array(json.loads(shipped_table.read_text())["table"])
            self.checkpoints = (shipped_table,)

    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        classes = np.array([catalog.RECEPTACLE_ID[r.cls] for r in query.home.receptacles])
        p_class = self.table[catalog.OBJECT_ID[query.target_class]][classes]
        if p_class.sum() == 0:  # a class never seen in training: fall back to the catalog's weights
            p_class = np.array([catalog.compatibility(query.target_class, r.cls) for r in query.home.receptacles])
        counts = np.bincount(classes, minlength=len(catalog.RECEPTACLE_CLASSES))[classes]
        p = p_class / counts  # the class's mass spread evenly over its instances
        p = p * [fits_on_surface(query.target_size, r.surface) for r in query.home.receptacles]
        return np.arange(len(classes)), p / p.sum()


class OraclePosterior(Method):
    """The exact habit posterior over receptacles, then the real placement field: the upper bound."""

    name = "oracle_posterior"
    exact_belief = True

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        receptacles, p = posterior(
            query.home, query.habit, query.target_class, query.assignment, query.tau, query.tau_f
        )
        picks = rng.choice(receptacles, size=k, p=p)
        return np.array([sample_on_receptacle(query.home, int(r), query.target_size, rng)[:3] for r in picks])

    def goals(self, query, agent_xy, rng, n: int = NUM_GOAL_SAMPLES) -> Prediction:
        receptacles, p = posterior(
            query.home, query.habit, query.target_class, query.assignment, query.tau, query.tau_f
        )
        return Prediction(None, receptacle_goals(query.home, receptacles, p, query.target_size))

    def belief(self, query: Query, rng: np.random.Generator, n: int = 0) -> Belief:
        return Belief(*posterior(query.home, query.habit, query.target_class, query.assignment, query.tau, query.tau_f))


class EmpiricalMean(Method):
    """Oracle point predictor: the mean of the OraclePosterior, sum_r p(r) * E[position on r].

    E[position on r] is the mean of `n_field` draws from r's placement field (fixed seed, cached).
    """

    name = "empirical_mean"
    is_point = True

    def __init__(self, n_field: int = 64):
        self.n_field = n_field
        self._field_means: dict[tuple[int, int, str], np.ndarray] = {}

    def field_mean(self, query: Query, receptacle: int) -> np.ndarray:
        key = (query.home.seed, receptacle, query.target_class)
        if key not in self._field_means:
            rng = np.random.default_rng([query.home.seed, receptacle])
            draws = [
                sample_on_receptacle(query.home, receptacle, query.target_size, rng)[:3] for _ in range(self.n_field)
            ]
            self._field_means[key] = np.mean(draws, axis=0)
        return self._field_means[key]

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        receptacles, p = posterior(
            query.home, query.habit, query.target_class, query.assignment, query.tau, query.tau_f
        )
        mean = sum(w * self.field_mean(query, int(r)) for r, w in zip(receptacles, p) if w > 0)
        return np.tile(mean, (k, 1))


@register(
    "freqprior",
    FreqPrior,
    tags=("distributional", "objnav", "belief", "receptacle"),
    loads="<data>/habit<h>/freq_prior.json",
)
def build_freqprior(context: BuildContext) -> FreqPrior:
    return FreqPrior(context.data, context.habit, list(context.checkpoints))


@register("empirical_mean", EmpiricalMean, tags=("distributional",))
def build_empirical_mean(context: BuildContext) -> EmpiricalMean:
    return EmpiricalMean()


@register("oracle_posterior", OraclePosterior, tags=("distributional", "objnav", "belief", "receptacle", "oracle"))
def build_oracle_posterior(context: BuildContext) -> OraclePosterior:
    return OraclePosterior()
