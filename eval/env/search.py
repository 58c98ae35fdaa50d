"""The search procedures of an ObjNav episode, chosen once per run (`search_for`) and handed to the
`EpisodeRunner`, which owns the world, the robot's motion and the episode's bookkeeping:

- `GoalListSearch`: the paper's search. The method's ranked goals (or, for an online method, one goal
  at a time) are visited in order until the target is seen, they run out or the budget is spent.
- `ExploringSearch`: a method that drives the robot itself through an `Explorer` (TAP-LGX).
- `BeliefSearch`: the shared search (`eval.env.belief_search`): the method's belief over receptacles,
  visited in the planner's order, re-planned after every visit and whenever the frames empty a goal.

Each returns (depth of the goal that found the target or None, goals visited, the goals in order).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from eval.core.protocol import MAX_GOALS, Goal, answer_kinds
from eval.env.belief_search import (
    LOOKAHEAD,
    PLANNERS,
    SERVICE_TICKS,
    TICKS_PER_M,
    EvidenceRule,
    SearchBelief,
    choose,
    visible_points,
)
from eval.env.explorer import Explorer

SEARCHES = ("paper", "belief")


class Search(ABC):
    """How an episode looks for its target; `runner` is the `EpisodeRunner` of the episode's home."""

    @abstractmethod
    def run(self, runner, query, method, rng: np.random.Generator, track) -> tuple[int | None, int, list[Goal]]:
        """(depth of the goal that found the target or None, goals visited, the goals in order)."""


class GoalListSearch(Search):
    """The paper's search over the method's first `max_goals` ranked goals, or asked goal by goal (`online`)."""

    def __init__(self, online: bool, max_goals: int = MAX_GOALS):
        self.online, self.max_goals = online, max_goals

    def run(self, runner, query, method, rng, track):
        ranked = []
        if not self.online:
            prediction = method.goals(query, np.array(track.executed[0]), rng)
            ranked = prediction.goals[: self.max_goals]
            samples = prediction.samples if prediction.samples is not None else np.zeros((0, 3))
            track.logger.predictions(0.0, samples, runner.located(ranked))
            runner.add_notes(track, prediction.notes)
        visited: list[int] = []
        found_depth, goals_visited = None, 0
        track.seen = runner.world.visible(query.target)
        for depth in range(1, self.max_goals + 1):
            if track.over():
                break
            if self.online:
                goal = runner.next_online_goal(query, method, visited)
            else:
                goal = ranked[depth - 1] if depth <= len(ranked) else None
            if goal is None:
                break
            goals_visited = depth
            if goal.receptacle is not None:
                visited.append(goal.receptacle)
            if self.online:
                ranked.append(goal)
                track.logger.predictions(track.time, np.zeros((0, 3)), runner.located(ranked))
            runner.visit(goal.point, depth, track)
            if track.over():
                found_depth = depth if track.seen else None
                break
        if self.online and callable(getattr(method, "notes", None)):
            runner.add_notes(track, method.notes(query))
        return found_depth, goals_visited, ranked


class ExploringSearch(Search):
    """An exploring method drives the robot itself through an `Explorer`; each action is a goal."""

    def run(self, runner, query, method, rng, track):
        explorer = Explorer(
            runner.world,
            runner.grid,
            track,
            lambda point, depth: runner.visit(point, depth, track),
            runner.view,
            runner.tick,
        )
        track.seen = runner.world.visible(query.target)
        if not track.over():
            method.explore(query, explorer, rng)
        return explorer.found_depth, len(explorer.goals), explorer.goals


class BeliefSearch(Search):
    """The method's belief over receptacles searched by `planner`, with evidence from every frame under `rule`."""

    def __init__(self, planner: str = "lookahead", rule: EvidenceRule = EvidenceRule()):
        if planner not in PLANNERS:
            raise ValueError(f"unknown planner {planner!r}; use one of {', '.join(PLANNERS)}")
        self.planner, self.rule = planner, rule

    def run(self, runner, query, method, rng, track):
        belief = SearchBelief(runner.home, method.belief(query, rng), query.target_size, rule=self.rule)
        removed = []

        def evidence() -> None:
            seen = visible_points(runner.world, belief.points, untested=belief.unseen)
            mass = belief.observe(seen)
            if mass > 0:
                removed.append((round(track.time, 3), {int(r): int(m.sum()) for r, m in seen.items()}, mass))
                if mass >= 0.01:
                    track.logger.event(
                        track.time,
                        "info",
                        "seen empty: "
                        + ", ".join(f"receptacle {r} ({int(m.sum())} points)" for r, m in seen.items())
                        + f", mass {mass:.3f}",
                    )

        track.evidence = evidence
        track.seen = runner.world.visible(query.target)
        goals, plans, found_depth = [], [], None
        while not track.over():
            candidates = belief.candidates()
            if not candidates:
                break
            masses = belief.masses()
            chosen = self._plan(runner, belief, candidates)
            point = belief.point(chosen)
            total = sum(masses.values())
            goals.append(Goal(point, masses[chosen] / total, chosen))
            plans.append(
                {
                    "time": round(track.time, 3),
                    "goal": chosen,
                    "belief": {
                        int(r): round(m / total, 5)
                        for r, m in sorted(masses.items(), key=lambda i: -i[1])
                        if m / total >= 1e-4
                    },
                }
            )
            track.logger.belief(track.time, runner.home, {r: m / total for r, m in masses.items()})
            track.logger.predictions(track.time, np.zeros((0, 3)), goals)  # the visit order so far
            before = masses[chosen]
            # a goal whose top the frames have emptied (most of its mass, or every point) is given up
            runner.visit(
                point, len(goals), track, abandon=lambda: belief.mass(chosen) < 0.1 * before or belief.all_seen(chosen)
            )
            if track.over():
                found_depth = len(goals) if track.seen else None
                break
            belief.visited(chosen)
        track.evidence = None
        track.notes["belief_search"] = {
            "planner": self.planner,
            **self.rule.trial(),
            "plans": plans,
            "evidence": [{"time": t, "points": p, "mass": round(m, 5)} for t, p, m in removed],
        }
        return found_depth, len(goals), goals

    def _plan(self, runner, belief: SearchBelief, candidates: list[int]) -> int:
        """The next receptacle: the planner over the heaviest LOOKAHEAD candidates, in ticks."""
        masses = belief.masses()
        top = sorted(candidates, key=lambda r: (-masses[r], r))[:LOOKAHEAD]
        here = runner.world.robot.base_pose(runner.world.data)[:2]
        views = [runner.view(belief.point(r)) for r in top]
        field_ = runner.grid.distance_field(here)
        start = np.array([runner.field_at(field_, v) for v in views]) * TICKS_PER_M + SERVICE_TICKS
        pair = (
            np.array([[runner.field_at(runner.view_field(a), b) for b in views] for a in views]) * TICKS_PER_M
            + SERVICE_TICKS
        )
        reachable = np.isfinite(start)
        if not reachable.any():
            return top[0]
        keep = np.flatnonzero(reachable)
        weights = np.array([masses[top[k]] for k in keep])
        rest = sum(masses.values()) - weights.sum()
        return top[keep[choose(self.planner, start[keep], pair[np.ix_(keep, keep)], weights, rest)]]


def belief_refusal(name: str, kinds) -> str | None:
    """Why a method with these answer kinds (`eval.methods.base.answer_kinds`) cannot run under the belief
    search, in one line; None when it can."""
    if "explores" in kinds:
        return f"{name} explores by itself and has no belief over receptacles; use --search paper"
    if "belief" not in kinds:
        return f"{name} has no belief over receptacles; use --search paper"
    return None


def search_for(
    method,
    search: str = "paper",
    *,
    max_goals: int = MAX_GOALS,
    planner: str = "lookahead",
    rule: EvidenceRule = EvidenceRule(),
) -> Search:
    """The search a run of `method` uses, chosen once from what it answers: `search` "paper" (an exploring
    method drives itself, an online one is asked goal by goal, else its ranked goals) or "belief" (its
    belief over receptacles, searched by `planner` under `rule`)."""
    kinds = answer_kinds(method)
    if search == "belief":
        refusal = belief_refusal(method.name, kinds)
        if refusal:
            raise ValueError(refusal)
        return BeliefSearch(planner, rule)
    if search != "paper":
        raise ValueError(f"unknown search {search!r}; use one of {', '.join(SEARCHES)}")
    if "explores" in kinds:
        return ExploringSearch()
    return GoalListSearch(online="online" in kinds, max_goals=max_goals)
