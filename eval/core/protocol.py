"""The task every method is evaluated on: what it is asked (`Query`), what it answers (`Goal`s ranked
by `rank_goals`), and the numbers of the FlowMaps protocols (docs/reference/models.md, "Protocols").

A method sees the scene at tau (every receptacle, every object's box and receptacle) and the hours
tau and tau_f; `history_*` (hours 0..tau) is there for the methods whose definition allows it
(last_seen, HOMER, SGM). The world at tau_f is never shown.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim.homespec import HomeSpec

import numpy as np

# Both protocols run on the 25 minival homes of a habit by default (sim.dataset.EVALUATION_SPLITS).
MINIVAL_HOMES = 25
# ObjNav: 5 target objects x 5 (tau, tau_f) pairs per home; up to K ranked goals from N_preds samples;
# success when the target is seen within the success distance before the step budget is spent.
TARGETS_PER_HOME = 5
PAIRS_PER_TARGET = 5
MAX_GOALS = 10
NUM_GOAL_SAMPLES = 25
BELIEF_SAMPLES = 100  # samples behind a sampling method's belief (the belief search)
STEP_BUDGET = 1000  # control ticks of 0.2 s
SUCCESS_DISTANCE = 1.25  # m, horizontal, robot axis to the target's centre
# Distributional: per (home, object) N_TAU evenly spaced tau, up to TAU_F_PER_TAU evenly spaced tau_f
# after each, at most MAX_PAIRS pairs; K_SAMPLES samples per pair.
K_SAMPLES = 50
N_TAU = 4
TAU_F_PER_TAU = 10
MAX_PAIRS = 30


def protocol_values() -> dict:
    """The protocol's numbers, as results files record them."""
    return {
        "homes": MINIVAL_HOMES,
        "targets_per_home": TARGETS_PER_HOME,
        "pairs_per_target": PAIRS_PER_TARGET,
        "max_goals": MAX_GOALS,
        "goal_samples": NUM_GOAL_SAMPLES,
        "step_budget": STEP_BUDGET,
        "success_distance_m": SUCCESS_DISTANCE,
    }


def query_pairs(T: int) -> list[tuple[int, int]]:
    """The distributional protocol's (tau, tau_f) pairs for a horizon of T hours."""
    pairs = []
    for tau in np.linspace(0, T - 2, N_TAU).round().astype(int):
        future = np.unique(np.linspace(tau + 1, T - 1, TAU_F_PER_TAU).round().astype(int))
        pairs += [(int(tau), int(f)) for f in future]
    return pairs[:MAX_PAIRS]


@dataclass(frozen=True)
class Query:
    home: HomeSpec
    habit: int
    target: int  # index into home.objects
    tau: int
    tau_f: int
    object_boxes: np.ndarray  # [N_obj, 6] at tau
    assignment: np.ndarray  # [N_obj] receptacle index per object at tau
    history_assignment: np.ndarray  # [tau + 1, N_obj]

    @property
    def target_class(self) -> str:
        return self.home.objects[self.target].cls

    @property
    def target_size(self):
        return self.home.objects[self.target].size


def query_at(
    home: HomeSpec, habit: int, assignment: np.ndarray, boxes: np.ndarray, target: int, tau: int, tau_f: int
) -> Query:
    """The query for object `target` from a trajectory's assignment [T, N_obj] and boxes [T, N_obj, 6]."""
    if not 0 <= tau < tau_f < len(assignment):
        raise ValueError(f"need 0 <= tau < tau_f < {len(assignment)}; got tau={tau}, tau_f={tau_f}")
    return Query(
        home,
        habit,
        target,
        tau,
        tau_f,
        np.asarray(boxes[tau], dtype=np.float64),
        np.asarray(assignment[tau]),
        np.asarray(assignment[: tau + 1]),
    )


@dataclass
class Goal:
    """A navigation goal: a 3-D point (metres) and the share of samples behind it."""

    point: np.ndarray
    mass: float
    receptacle: int | None = None  # set by receptacle-level methods


@dataclass(frozen=True)
class Belief:
    """A method's answer as a probability over the home's receptacles: indices, masses summing to 1 and,
    where the method has them, the points on each top that its mass stands for (FlowMaps' samples)."""

    receptacles: np.ndarray  # [n] receptacle indices
    mass: np.ndarray  # [n], sums to 1
    points: dict = field(default_factory=dict)  # receptacle index -> [m, 3] points on its top

    @classmethod
    def of_probabilities(cls, receptacles, p) -> Belief:
        """A receptacle-level method's belief: its (receptacle indices, probabilities summing to 1)."""
        return cls(np.asarray(receptacles), np.asarray(p, dtype=float))

    @classmethod
    def of_points(cls, home: HomeSpec, points: np.ndarray) -> Belief:
        """Each point assigned to the receptacle top nearest it; masses are the shares of the points."""
        owners = nearest_receptacles(home, points)
        receptacles, counts = np.unique(owners, return_counts=True)
        return cls(receptacles, counts / counts.sum(), {int(r): points[owners == r] for r in receptacles})


def nearest_receptacles(home: HomeSpec, points) -> np.ndarray:
    """The receptacle whose top is nearest to each point [N, >= 3]: horizontal distance to the top's
    rectangle, then height above it, then the layout order; where a point goal (FlowMaps) lies, in the
    receptacles' terms. Returns receptacle indices [N]."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, np.shape(points)[-1])
    surfaces = np.array([rec.surface for rec in home.receptacles], dtype=np.float64)  # [R, 5]
    x, y, z = (points[:, None, k] for k in range(3))
    horizontal = np.hypot(
        np.maximum(np.maximum(surfaces[None, :, 0] - x, 0.0), x - surfaces[None, :, 2]),
        np.maximum(np.maximum(surfaces[None, :, 1] - y, 0.0), y - surfaces[None, :, 3]),
    )
    height = np.where(horizontal == horizontal.min(axis=1, keepdims=True), np.abs(z - surfaces[None, :, 4]), np.inf)
    indices = np.array([rec.index for rec in home.receptacles])
    return indices[np.argmin(height, axis=1)]


def nearest_receptacle(home: HomeSpec, point) -> int:
    """`nearest_receptacles` of one point."""
    return int(nearest_receptacles(home, np.asarray(point, dtype=np.float64)[None, :3])[0])


def rank_goals(boxes: np.ndarray, agent_xy: np.ndarray, eps: float = 1.0, min_samples: int = 2) -> list[Goal]:
    """Cluster sampled boxes [N, 6] with DBSCAN on floor (x, y); goals by mass, ties by distance to the agent.

    A goal's point is its cluster's mean centre (x, y, z) and its mass the share of the N samples.
    DBSCAN's noise samples become single-sample goals, so they rank after every real cluster.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 6 or len(boxes) == 0:
        raise ValueError(f"boxes must be a non-empty [N, 6] array; got shape {boxes.shape}")
    from sklearn.cluster import DBSCAN  # imported here: about a second, and only sampling methods cluster

    labels = DBSCAN(eps=eps, min_samples=min_samples).fit(boxes[:, :2]).labels_
    groups = [np.flatnonzero(labels == label) for label in np.unique(labels[labels >= 0])]
    groups += [np.array([index]) for index in np.flatnonzero(labels < 0)]
    goals = [Goal(point=boxes[group, :3].mean(axis=0), mass=len(group) / len(boxes)) for group in groups]
    agent_xy = np.asarray(agent_xy, dtype=np.float64)[:2]
    return sorted(goals, key=lambda goal: (-goal.mass, float(np.linalg.norm(goal.point[:2] - agent_xy))))


# What a method can answer, each kind by the method that answers it (eval.methods.base declares them on the
# base classes); the protocols and the episode runner dispatch on these kinds, never on a method's name.
ANSWERS = {
    "samples": "sample",
    "goals": "goals",
    "online": "next_goal",
    "explores": "explore",
    "belief": "belief",
    "receptacles": "receptacle_probabilities",
}


def answer_kinds(method) -> frozenset[str]:
    """What a method (an instance or a class) answers: the kinds whose method it defines, not abstract."""
    abstract = getattr(method, "__abstractmethods__", frozenset())
    return frozenset(
        kind
        for kind, attribute in ANSWERS.items()
        if callable(getattr(method, attribute, None)) and attribute not in abstract
    )
