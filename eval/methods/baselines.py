"""Navigation baselines that rank receptacles: random, last seen, and the online OSG / CEG planners
with the class co-occurrence prior (SP), as the FlowMaps appendix defines them."""

from __future__ import annotations

from sim.homespec import fits_on_surface

import numpy as np

from eval.core.protocol import NUM_GOAL_SAMPLES, Belief, Goal, Query
from eval.methods.base import Method, OnlineMethod, Prediction, receptacle_goals, receptacle_point
from eval.methods.priors import FreqPrior, build_freqprior
from eval.methods.registry import BuildContext, register

MAX_RECEPTACLES = 10
MIN_DISTANCE = 0.25  # m, the CEG guard against dividing by a vanishing distance
OSG_ALPHA = 0.5


def _candidates(query: Query) -> np.ndarray:
    """Receptacles the target fits on (what any searcher would consider)."""
    return np.array([r.index for r in query.home.receptacles if fits_on_surface(query.target_size, r.surface)])


class RandomOrder(Method):
    """Receptacles in a uniformly random order."""

    name = "random"

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        picks = rng.choice(_candidates(query), size=k)
        return np.array([receptacle_point(query.home, int(r), query.target_size) for r in picks])

    def belief(self, query: Query, rng: np.random.Generator, n: int = 0) -> Belief:
        """Uniform over the receptacles the target fits on."""
        candidates = _candidates(query)
        return Belief(candidates, np.full(len(candidates), 1.0 / len(candidates)))

    def goals(self, query, agent_xy, rng, n: int = NUM_GOAL_SAMPLES) -> Prediction:
        order = rng.permutation(_candidates(query))
        weights = np.linspace(1.0, 0.5, len(order))  # rank only; the values carry no probability
        return Prediction(None, receptacle_goals(query.home, order, weights, query.target_size))


class LastSeen(Method):
    """Where the object was last seen (at tau), then its earlier places by recency, then FreqPrior."""

    name = "last_seen"

    def __init__(self, prior: FreqPrior):
        self.prior = prior
        self.checkpoints = prior.checkpoints

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        return np.tile(query.object_boxes[query.target, :3], (k, 1))

    def goals(self, query, agent_xy, rng, n: int = NUM_GOAL_SAMPLES) -> Prediction:
        history = query.history_assignment[:, query.target]
        order: list[int] = []
        for receptacle in history[::-1]:
            if int(receptacle) not in order:
                order.append(int(receptacle))
        receptacles, p = self.prior.receptacle_probabilities(query)
        order += [int(r) for r in receptacles[np.argsort(-p, kind="stable")] if p[r] > 0 and int(r) not in order]
        goals = [Goal(receptacle_point(query.home, r, query.target_size), None, r) for r in order]
        goals[0] = Goal(query.object_boxes[query.target, :3].copy(), None, order[0])  # the exact last sighting
        return Prediction(None, goals[:MAX_RECEPTACLES])

    def belief(self, query: Query, rng: np.random.Generator, n: int = 0) -> Belief:
        """Its order as rank-softmax masses (rank i: mass proportional to exp(-i)), the first at the exact
        last sighting."""
        goals = self.goals(query, query.object_boxes[query.target, :2], rng).goals
        mass = np.exp(-np.arange(len(goals)))
        return Belief(
            np.array([g.receptacle for g in goals]), mass / mass.sum(), {goals[0].receptacle: goals[0].point[None]}
        )


class ScoredSearch(OnlineMethod):
    """OSG / CEG: re-score the unvisited receptacles from the agent's position after every failed
    visit; visited ones get p = 0 and the rest is renormalised. The probabilities come from the SP
    prior (FreqPrior) or from an LLM."""

    def __init__(self, prior, kind: str, source: str = "sp"):
        """`prior`: what gives the receptacle probabilities (FreqPrior for SP, an LLM for OSG+LLM / CEG+LLM)."""
        if kind not in ("osg", "ceg"):
            raise ValueError(f"unknown scored search {kind!r}; use 'osg' or 'ceg'")
        self.prior, self.kind = prior, kind
        self.checkpoints = prior.checkpoints
        self.name = f"{kind}_{source}"

    def belief(self, query: Query, rng: np.random.Generator, n: int = 0) -> Belief:
        """The prior's: under the belief search, the shared planner replaces OSG's and CEG's rules."""
        receptacles, p = self.prior.receptacle_probabilities(query)
        return Belief(np.asarray(receptacles), np.asarray(p, dtype=float))

    def notes(self, query: Query) -> dict | None:
        """What the prior wants in the episode's row and log (an LLM's prompt and reply), if anything."""
        return self.prior.notes(query) if callable(getattr(self.prior, "notes", None)) else None

    def next_goal(self, query: Query, visited: list[int], distance_to) -> Goal | None:
        if len(visited) >= MAX_RECEPTACLES:
            return None
        receptacles, p = self.prior.receptacle_probabilities(query)
        p = p.copy()
        p[visited] = 0.0
        if p.sum() <= 0:
            return None
        p /= p.sum()
        best, best_score = None, -np.inf
        for r in receptacles[p > 0]:
            point = receptacle_point(query.home, int(r), query.target_size)
            d = distance_to(point)
            if not np.isfinite(d):
                continue
            score = (
                p[r] / max(d, MIN_DISTANCE)
                if self.kind == "ceg"
                else OSG_ALPHA / max(d, MIN_DISTANCE) + (1 - OSG_ALPHA) * p[r]
            )
            if score > best_score:
                best, best_score = int(r), score
        if best is None:
            return None
        return Goal(receptacle_point(query.home, best, query.target_size), float(p[best]), best)


@register("last_seen", LastSeen, tags=("objnav", "belief", "receptacle"), loads="as freqprior")
def build_last_seen(context: BuildContext) -> LastSeen:
    return LastSeen(build_freqprior(context))


@register("ceg_sp", ScoredSearch, tags=("objnav",), loads="as freqprior")
def build_ceg_sp(context: BuildContext) -> ScoredSearch:
    return ScoredSearch(build_freqprior(context), "ceg")


@register("osg_sp", ScoredSearch, tags=("objnav",), loads="as freqprior")
def build_osg_sp(context: BuildContext) -> ScoredSearch:
    return ScoredSearch(build_freqprior(context), "osg")


@register("random", RandomOrder, tags=("objnav", "belief"))
def build_random(context: BuildContext) -> RandomOrder:
    return RandomOrder()
