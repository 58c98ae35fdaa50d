"""What every method is: a `Method` answers a `Query` (eval.core.protocol) with samples (distributional) or
ranked goals (ObjNav); an `OnlineMethod` is asked for one goal at a time; an `ExploringMethod` drives
the robot itself; a `ReceptacleMethod` scores receptacles.

The answer kinds (`ANSWERS`) are declared once, as the methods a class defines; the protocols and the
episode runner dispatch on them (`answer_kinds`), never on a method's name:

    samples      sample(query, k, rng) -> [k, 3] centres              the distributional protocol
    goals        goals(query, agent_xy, rng) -> Prediction            ObjNav's goal list
    online       next_goal(query, visited, distance_to) -> Goal       ObjNav, one goal at a time
    explores     explore(query, explorer, rng)                        ObjNav, driving the robot itself
    belief       belief(query, rng) -> Belief                         the belief search
    receptacles  receptacle_probabilities(query) -> (indices, p)      receptacle accuracy
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

from sim.homespec import HomeSpec

import numpy as np

from eval.core.protocol import BELIEF_SAMPLES, NUM_GOAL_SAMPLES, Belief, Goal, Query, rank_goals


class Method(ABC):
    """A method draws K object-centre samples [K, 3] for a query; ObjNav ranks goals from them.

    Point predictors (`is_point = True`) repeat one point; receptacle-level methods override `goals`.
    """

    name = "method"
    is_point = False
    exact_belief = False  # True: `belief` is exact probabilities (no sampling); else it is made from samples
    checkpoints: tuple[Path, ...] = ()  # what it loaded (checkpoints, prior tables), for provenance

    @abstractmethod
    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        """K predicted centres (x, y, z) of the queried object at tau_f."""

    def sample_many(self, queries: list[Query], k: int, rng: np.random.Generator) -> list[np.ndarray]:
        """K samples for each of several queries (FlowMaps batches those that share a scene)."""
        return [self.sample(query, k, rng) for query in queries]

    def goals(
        self, query: Query, agent_xy: np.ndarray, rng: np.random.Generator, n: int = NUM_GOAL_SAMPLES
    ) -> Prediction:
        """Ranked goals from DBSCAN clusters of n samples (the paper's ObjNav protocol)."""
        centres = self.sample(query, n, rng)
        boxes = np.concatenate([centres, np.tile(np.asarray(query.target_size), (len(centres), 1))], axis=1)
        return Prediction(centres, rank_goals(boxes, agent_xy))

    def belief(self, query: Query, rng: np.random.Generator, n: int = BELIEF_SAMPLES) -> Belief:
        """n samples, each on the receptacle top nearest it (the belief search's input)."""
        return Belief.of_points(query.home, self.sample(query, n, rng))


@dataclass(frozen=True)
class Prediction:
    """What a method answers an ObjNav episode with: ranked goals, and the samples behind them if any."""

    samples: np.ndarray | None  # [N, 3]
    goals: list[Goal]
    notes: dict | None = None  # what the method wants in the episode's row and log (an LLM's prompt and reply)


class OnlineMethod(ABC):
    """Asked for one goal at a time from where the agent stands, given the receptacles visited so far."""

    name = "online"
    checkpoints: tuple[Path, ...] = ()

    @abstractmethod
    def next_goal(self, query: Query, visited: list[int], distance_to) -> Goal | None:
        """The next receptacle to visit; `distance_to(point)` is the geodesic distance from the agent."""


class ExploringMethod(ABC):
    """Drives the robot itself through the episode's `eval.env.explorer.Explorer` (scan, advance, go to)."""

    name = "exploring"
    checkpoints: tuple[Path, ...] = ()

    @abstractmethod
    def explore(self, query: Query, explorer, rng: np.random.Generator) -> None:
        """Search until `explorer.over` (target seen or ticks spent) or the method gives up."""


class ReceptacleMethod(Method):
    """A method that scores receptacles: goals are its top 10 receptacles, samples are drawn receptacle
    by probability, then uniformly on that receptacle's top (FreqPrior, HOMER, SGM)."""

    exact_belief = True

    @abstractmethod
    def receptacle_probabilities(self, query: Query) -> tuple[np.ndarray, np.ndarray]:
        """(receptacle indices, probabilities summing to 1) for the queried object at tau_f."""

    def draw(self, query: Query, receptacles, p, k: int, rng: np.random.Generator) -> np.ndarray:
        picks = rng.choice(receptacles, size=k, p=p)
        return np.array(
            [uniform_on_surface(query.home.receptacles[int(r)].surface, query.target_size, rng) for r in picks]
        )

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        return self.draw(query, *self.receptacle_probabilities(query), k, rng)

    def goals(self, query, agent_xy, rng, n: int = NUM_GOAL_SAMPLES) -> Prediction:
        receptacles, p = self.receptacle_probabilities(query)
        return Prediction(None, receptacle_goals(query.home, receptacles, p, query.target_size))

    def belief(self, query: Query, rng: np.random.Generator, n: int = BELIEF_SAMPLES) -> Belief:
        return Belief.of_probabilities(*self.receptacle_probabilities(query))


def find_method_checkpoint(roots, habit: int, model: str, marker: str = "checkpoint.json") -> Path:
    """<root>/habit<h>/<model> under the first root (a path or a list of them) holding `marker`; else a
    FileNotFoundError that says which command trains it (`python -m eval.methods.<model> train`)."""
    roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
    candidates = [Path(root) / f"habit{habit}" / model for root in roots]
    for path in candidates:
        if (path / marker).is_file():
            return path
    raise FileNotFoundError(
        f"no {model.upper()} checkpoint for habit {habit} (looked in "
        f"{', '.join(map(str, candidates))}); train one with "
        f"`python -m eval.methods.{model} train --habit {habit}`"
    )


def uniform_on_surface(surface, size, rng: np.random.Generator) -> np.ndarray:
    """A centre drawn uniformly among those that keep the object's footprint on the surface."""
    from sim.surfaces import footprint_on

    w, d = footprint_on(size, surface)
    x0, y0, x1, y1, z = surface
    return np.array(
        [
            rng.uniform(x0 + w / 2, max(x0 + w / 2, x1 - w / 2)),
            rng.uniform(y0 + d / 2, max(y0 + d / 2, y1 - d / 2)),
            z + size[2] / 2,
        ]
    )


def receptacle_point(home: HomeSpec, index: int, size) -> np.ndarray:
    """Where an object of `size` would stand at the middle of a receptacle's top surface."""
    x0, y0, x1, y1, z = home.receptacles[index].surface
    return np.array([(x0 + x1) / 2, (y0 + y1) / 2, z + size[2] / 2])


def receptacle_goals(home: HomeSpec, receptacles, probabilities, size, limit: int = 10) -> list[Goal]:
    """Goals at receptacles ranked by probability (ties by index), at most `limit`."""
    order = sorted(range(len(receptacles)), key=lambda k: (-probabilities[k], receptacles[k]))
    return [
        Goal(receptacle_point(home, int(receptacles[k]), size), float(probabilities[k]), int(receptacles[k]))
        for k in order[:limit]
        if probabilities[k] > 0
    ]
