"""One object-navigation episode: the world set to tau_f, the method's ranked goals, the robot driving
to a viewing pose of each in MuJoCo physics and scanning there, until the target is seen within the
success distance, the goals run out, or the step budget is spent. Every tick can be logged."""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from eval.env.belief_search import (
    LOOKAHEAD,
    EvidenceRule,
    SERVICE_TICKS,
    TICKS_PER_M,
    SearchBelief,
    choose,
    visible_points,
)
from eval.env.explorer import Explorer
from eval.env.world import World
from eval.protocol import MAX_GOALS, PAIRS_PER_TARGET, STEP_BUDGET, TARGETS_PER_HOME, Goal, nearest_receptacle, query_at
from robots.stepping import TICK_S
from robots.navigation import navigate, scan, turn_to
from robots.planner import OccupancyGrid
from sim.dataset import ensure_minival, home_path, load_home

DRIVE_POSTURE = (0.35, 0.0, -0.45)  # torso up (camera at ~1.42 m), head tilted down: sees over table tops
TURN_TICKS = 40
SCAN_TICKS = 60


@dataclass(frozen=True)
class EpisodeSpec:
    index: int
    habit: int
    home_seed: int
    target: int  # object index
    tau: int
    tau_f: int
    start: tuple[float, float, float]


@dataclass
class EpisodeResult:
    spec: EpisodeSpec
    method: str
    target_class: str
    found_depth: int | None
    steps: int
    path_length: float
    shortest_path: float
    failure: str | None  # None (found), "mode_exhaustion" or "step_budget"
    goals_visited: int
    wall_time_s: float
    mcap: str | None = None
    # The ranked goals (the online planners': those asked for), best first: rank, point [x, y, z], mass,
    # receptacle (the method's, else the one whose top is nearest) and whether the robot went there.
    goals: list = field(default_factory=list)
    notes: dict = field(default_factory=dict)  # the method's notes on the episode (an LLM's prompt, reply, repairs)

    def to_row(self) -> dict:
        row = asdict(self)
        row.update(row.pop("spec"))
        return row


def _path_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def shortest_to_target(grid: OccupancyGrid, start_xy, target_centre) -> float:
    """Geodesic length from the start to the nearest pose that views the target."""
    pose = grid.viewing_pose(target_centre, from_xy=start_xy)
    return _path_length(grid.plan(start_xy, pose[:2]))


def episode_specs(data: Path, habit: int, seed: int, episodes: int | None = None, workers: int = 1) -> list[EpisodeSpec]:
    """The ObjNav protocol's episodes, a pure function of (habit, seed): per minival home, 5 targets x 5
    (tau, tau_f) pairs and a random free start pose each; the first `episodes` of them when given.
    Missing minival homes are generated first, on `workers` processes."""
    specs = []
    for home_seed in ensure_minival(data, habit, workers):
        record = load_home(home_path(data, habit, "val", home_seed))
        rng = np.random.default_rng([seed, habit, home_seed])
        grid = OccupancyGrid.from_home(record.home)
        T, n_objects = record.assignment.shape
        targets = rng.choice(n_objects, size=min(TARGETS_PER_HOME, n_objects), replace=False)
        for target in sorted(int(t) for t in targets):
            for _ in range(PAIRS_PER_TARGET):
                tau = int(rng.integers(0, T - 1))
                tau_f = int(rng.integers(tau + 1, T))
                specs.append(EpisodeSpec(len(specs), habit, home_seed, target, tau, tau_f, random_start(grid, rng)))
                if episodes is not None and len(specs) >= episodes:
                    return specs
    return specs


def random_start(grid: OccupancyGrid, rng: np.random.Generator) -> tuple[float, float, float]:
    """A start pose (x, y, yaw): the centre of a uniform free cell of the main component, a uniform heading."""
    free = np.argwhere(grid.components == grid.main_component)
    x, y = grid.raster.centres(free[rng.integers(len(free))][None])[0]
    return float(x), float(y), float(rng.uniform(-np.pi, np.pi))


def start_episode(world: World, record, spec: EpisodeSpec) -> None:
    """The world at the spec's tau_f, the robot at its start pose in the driving posture."""
    world.set_time(record, spec.tau_f)
    world.robot.set_base_pose(world.data, *spec.start)
    world.robot.set_posture(world.data, *DRIVE_POSTURE)
    mujoco.mj_forward(world.model, world.data)


class NullLogger:
    """The logger of an episode that is not logged: every record is dropped."""

    def metadata(self, values: dict) -> None:
        pass

    def scene(self, home, boxes, target: int, t: float) -> None:
        pass

    def pose(self, t: float, x: float, y: float, yaw: float, camera_pose=None) -> None:
        pass

    def image(self, t: float, render) -> None:
        pass

    def predictions(self, t: float, samples, goals) -> None:
        pass

    def belief(self, t: float, home, masses: dict) -> None:
        pass

    def path(self, t: float, name: str, points) -> None:
        pass

    def event(self, t: float, level: str, message: str) -> None:
        pass

    def llm(self, t: float, exchange: dict) -> None:
        pass

    def outcome(self, values: dict) -> None:
        pass


@dataclass
class _Track:
    """What an episode accumulates tick by tick: steps, the executed path, whether the target was seen."""

    world: World
    target: int
    budget: int
    logger: object
    executed: list
    steps: int = 0
    travelled: float = 0.0
    seen: bool = False
    notes: dict = field(default_factory=dict)
    evidence: object = None  # called after every tick that does not end the episode (the belief search)

    @property
    def time(self) -> float:
        return self.steps * TICK_S

    def over(self) -> bool:
        return self.seen or self.steps >= self.budget

    def left(self) -> int:
        return self.budget - self.steps

    def log_pose(self, t: float) -> None:
        data, robot = self.world.data, self.world.robot
        self.logger.pose(t, *robot.base_pose(data), camera_pose=(data.cam_xpos[robot.camera], data.cam_xmat[robot.camera]))
        self.logger.image(t, self.world.render_view)

    def tick(self) -> bool:
        """After every control tick: accumulate the path, log, check visibility; True ends the motion."""
        self.steps += 1
        xy = self.world.robot.base_pose(self.world.data)[:2].copy()
        self.travelled += float(np.linalg.norm(xy - self.executed[-1]))
        self.executed.append(xy)
        self.log_pose(self.time)
        self.seen = self.seen or self.world.visible(self.target)
        if self.evidence is not None and not self.over():
            self.evidence()
        return self.over()


class EpisodeRunner:
    """Runs episodes of one home (the world and occupancy grid are built once per home)."""

    def __init__(self, record, world_start=(0.0, 0.0, 0.0), view_width: int | None = None, world: World | None = None,
                 grid: OccupancyGrid | None = None, tick=None):
        """`view_width`: the width of the logged camera images (default: the visibility render's).
        `world`, `grid`, `tick`: run in a world and grid built elsewhere and advance each control tick
        with `tick(base, head)` (an environment's step) instead of `robots.stepping.advance_tick`."""
        self.record = record
        self.home = record.home
        self.grid = grid or OccupancyGrid.from_home(self.home)
        self.world = world or World(self.home, world_start, view_width=view_width)
        self._tick = tick
        self._views: dict[tuple, np.ndarray] = {}
        self._fields: dict[tuple, np.ndarray] = {}  # geodesic distance fields from viewing poses

    def close(self) -> None:
        self.world.close()

    def run(self, spec: EpisodeSpec, method, rng: np.random.Generator, logger=None, budget: int = STEP_BUDGET,
            max_goals: int = MAX_GOALS, metadata: dict | None = None, search: str = "paper",
            planner: str = "lookahead", rule: EvidenceRule = EvidenceRule()) -> EpisodeResult:
        """One episode of `method` (a `Method`, or an `OnlineMethod` asked goal by goal); `metadata` is
        added to the logged episode metadata (the run's provenance). `search="belief"`: the method's
        belief searched by the shared planner (`eval.env.belief_search`) with evidence from every frame;
        `rule`: how the frames change the belief (the rule in use unless a trial's)."""
        started = time.perf_counter()
        record, logger = self.record, logger or NullLogger()
        query = query_at(self.home, spec.habit, record.assignment, record.boxes, spec.target, spec.tau, spec.tau_f)
        shortest = self._reset(spec)
        track = _Track(self.world, spec.target, budget, logger, executed=[np.array(spec.start[:2])])
        logger.metadata({"method": method.name, **asdict(spec), "target_class": query.target_class,
                         "shortest_path_m": shortest, "budget": budget,
                         "target_box_tau": record.boxes[spec.tau, spec.target].tolist(),
                         "target_box_tau_f": record.boxes[spec.tau_f, spec.target].tolist(), **(metadata or {})})
        logger.scene(self.home, record.boxes[spec.tau_f], spec.target, 0.0)
        track.log_pose(0.0)
        if search == "belief":
            found_depth, goals_visited, goals = self._belief_search(query, method, rng, track, planner, rule)
        elif search == "paper":
            found_depth, goals_visited, goals = self._search(query, method, rng, track, max_goals)
        else:
            raise ValueError(f"unknown search {search!r}; use 'paper' or 'belief'")
        if track.seen and found_depth is None:
            found_depth = max(goals_visited, 1)  # seen from the start pose or on the way to the first goal
        failure = None if found_depth is not None else ("step_budget" if track.steps >= budget else "mode_exhaustion")
        result = EpisodeResult(spec, method.name, query.target_class, found_depth, track.steps, track.travelled,
                               shortest, failure, goals_visited, time.perf_counter() - started, goals=goals,
                               notes=track.notes)
        logger.path(track.time, "executed", np.array(track.executed))
        logger.event(track.time, "info" if failure is None else "warning",
                     f"target seen at depth {found_depth}" if failure is None else f"failure: {failure}")
        logger.outcome(result.to_row())
        return result

    def _reset(self, spec: EpisodeSpec) -> float:
        """The world at tau_f, the robot at the start in its driving posture; the shortest path's length."""
        start_episode(self.world, self.record, spec)
        return shortest_to_target(self.grid, spec.start[:2], self.record.boxes[spec.tau_f, spec.target, :3])

    def _search(self, query, method, rng: np.random.Generator, track: _Track, max_goals: int):
        """Visit the method's goals in order until the target is seen, they run out or the budget is spent:
        (depth of the goal that found the target or None, goals visited, the ranked goals as row entries)."""
        if callable(getattr(method, "explore", None)):
            return self._explore(query, method, rng, track)
        online = callable(getattr(method, "next_goal", None))
        ranked = []
        if not online:
            prediction = method.goals(query, np.array(track.executed[0]), rng)
            ranked = prediction.goals[:max_goals]
            track.logger.predictions(0.0, prediction.samples if prediction.samples is not None else np.zeros((0, 3)),
                                     self._located(ranked))
            self._add_notes(track, prediction.notes)
        visited: list[int] = []
        found_depth, goals_visited = None, 0
        track.seen = self.world.visible(query.target)
        for depth in range(1, max_goals + 1):
            if track.over():
                break
            goal = self._next_online_goal(query, method, visited) if online else \
                (ranked[depth - 1] if depth <= len(ranked) else None)
            if goal is None:
                break
            goals_visited = depth
            if goal.receptacle is not None:
                visited.append(goal.receptacle)
            if online:
                ranked.append(goal)
                track.logger.predictions(track.time, np.zeros((0, 3)), self._located(ranked))
            self._visit(goal.point, depth, track)
            if track.over():
                found_depth = depth if track.seen else None
                break
        if online and callable(getattr(method, "notes", None)):
            self._add_notes(track, method.notes(query))
        return found_depth, goals_visited, self._goal_rows(ranked, goals_visited)

    def _explore(self, query, method, rng: np.random.Generator, track: _Track):
        """An exploring method drives the robot itself through an `Explorer`; each action is a goal."""
        explorer = Explorer(self.world, self.grid, track, lambda point, depth: self._visit(point, depth, track),
                            self._view, self._tick)
        track.seen = self.world.visible(query.target)
        if not track.over():
            method.explore(query, explorer, rng)
        return explorer.found_depth, len(explorer.goals), self._goal_rows(explorer.goals, len(explorer.goals))

    def _belief_search(self, query, method, rng: np.random.Generator, track: _Track, planner: str,
                       rule: EvidenceRule = EvidenceRule()):
        """Visit receptacles in the planner's order, re-planned after every visit and whenever the frames
        empty the current goal, until the target is seen, the belief has nowhere left or the budget ends."""
        if not callable(getattr(method, "belief", None)):
            raise ValueError(f"{method.name} has no belief over receptacles; it cannot run under --search belief")
        belief = SearchBelief(self.home, method.belief(query, rng), query.target_size, rule=rule)
        removed = []

        def evidence() -> None:
            seen = visible_points(self.world, belief.points, untested=belief.unseen)
            mass = belief.observe(seen)
            if mass > 0:
                removed.append((round(track.time, 3), {int(r): int(m.sum()) for r, m in seen.items()}, mass))
                if mass >= 0.01:
                    track.logger.event(track.time, "info", "seen empty: " + ", ".join(
                        f"receptacle {r} ({int(m.sum())} points)" for r, m in seen.items()) + f", mass {mass:.3f}")

        track.evidence = evidence
        track.seen = self.world.visible(query.target)
        goals, plans, found_depth = [], [], None
        while not track.over():
            candidates = belief.candidates()
            if not candidates:
                break
            masses = belief.masses()
            chosen = self._plan(belief, candidates, planner)
            point = belief.point(chosen)
            total = sum(masses.values())
            goals.append(Goal(point, masses[chosen] / total, chosen))
            plans.append({"time": round(track.time, 3), "goal": chosen,
                          "belief": {int(r): round(m / total, 5) for r, m in sorted(masses.items(), key=lambda i: -i[1])
                                     if m / total >= 1e-4}})
            track.logger.belief(track.time, self.home, {r: m / total for r, m in masses.items()})
            track.logger.predictions(track.time, np.zeros((0, 3)), goals)  # the visit order so far
            before = masses[chosen]
            # a goal whose top the frames have emptied (most of its mass, or every point) is given up
            self._visit(point, len(goals), track,
                        abandon=lambda: belief.mass(chosen) < 0.1 * before or belief.all_seen(chosen))
            if track.over():
                found_depth = len(goals) if track.seen else None
                break
            belief.visited(chosen)
        track.evidence = None
        track.notes["belief_search"] = {"planner": planner, **rule.trial(),
                                        "plans": plans,
                                        "evidence": [{"time": t, "points": p, "mass": round(m, 5)} for t, p, m in removed]}
        return found_depth, len(goals), self._goal_rows(goals, len(goals))

    def _plan(self, belief: SearchBelief, candidates: list[int], planner: str) -> int:
        """The next receptacle: the planner over the heaviest LOOKAHEAD candidates, in ticks."""
        masses = belief.masses()
        top = sorted(candidates, key=lambda r: (-masses[r], r))[:LOOKAHEAD]
        here = self.world.robot.base_pose(self.world.data)[:2]
        views = [self._view(belief.point(r)) for r in top]
        field_ = self.grid.distance_field(here)
        start = np.array([self._field_at(field_, v) for v in views]) * TICKS_PER_M + SERVICE_TICKS
        pair = np.array([[self._field_at(self._view_field(a), b) for b in views] for a in views]) * TICKS_PER_M \
            + SERVICE_TICKS
        reachable = np.isfinite(start)
        if not reachable.any():
            return top[0]
        keep = np.flatnonzero(reachable)
        weights = np.array([masses[top[k]] for k in keep])
        rest = sum(masses.values()) - weights.sum()
        return top[keep[choose(planner, start[keep], pair[np.ix_(keep, keep)], weights, rest)]]

    def _view_field(self, view: np.ndarray) -> np.ndarray:
        key = tuple(np.round(view[:2], 3))
        if key not in self._fields:
            self._fields[key] = self.grid.distance_field(view[:2])
        return self._fields[key]

    def _field_at(self, field_: np.ndarray, view: np.ndarray) -> float:
        return float(field_[self.grid.raster.cell_of(view[:2])])

    def _goal_rows(self, ranked: list[Goal], goals_visited: int) -> list[dict]:
        return [{"rank": rank, "point": [float(v) for v in goal.point],
                 "mass": None if goal.mass is None else float(goal.mass), "receptacle": goal.receptacle,
                 "visited": rank <= goals_visited} for rank, goal in enumerate(self._located(ranked), start=1)]

    @staticmethod
    def _add_notes(track: _Track, notes: dict | None) -> None:
        """A method's notes into the row; its LLM exchanges (notes["llm"], a list) onto the log's LLM topic."""
        for name, note in (notes or {}).items():
            if name == "llm":
                track.notes.setdefault("llm", []).extend(note)
                for entry in note:
                    track.logger.llm(track.time, entry)
            else:
                track.notes[name] = note
                track.logger.event(track.time, "info", f"{name}: {json.dumps(note)}")

    def _located(self, goals: list) -> list[Goal]:
        """The goals with a receptacle each: the method's, else the one whose top is nearest the point."""
        return [goal if goal.receptacle is not None else
                Goal(goal.point, goal.mass, nearest_receptacle(self.home, goal.point)) for goal in goals]

    def _next_online_goal(self, query, method, visited: list[int]):
        field_ = self.grid.distance_field(self.world.robot.base_pose(self.world.data)[:2])
        return method.next_goal(query, visited, lambda p: self._field_at_view(field_, p))

    def _visit(self, point, depth: int, track: _Track, abandon=None) -> None:
        """Drive to the pose that views a goal point, turn to face it and scan, each until the episode ends
        (or, on the way, until `abandon()`: the belief search's goal emptied by what the camera saw)."""
        model, data, robot, logger = self.world.model, self.world.data, self.world.robot, track.logger
        pose = self._view(point)
        robot.set_head_ctrl(data, *DRIVE_POSTURE[1:])
        logger.event(track.time, "info", f"goal {depth} started")
        until = track.tick if abandon is None else (lambda: track.tick() or abandon())
        navigation = navigate(model, data, robot, self.grid, pose[:2], max_ticks=track.left(), until=until,
                              tick=self._tick)
        if abandon is not None and not track.over() and abandon():
            logger.event(track.time, "info", f"goal {depth} abandoned: seen empty on the way")
            return
        logger.path(track.time, f"planned_{depth}", navigation.planned)
        logger.event(track.time, "info", f"goal {depth} reached" if navigation.reached()
                     else f"goal {depth}: stopped {navigation.end_error:.2f} m short")
        if track.over():
            return
        x, y, _ = robot.base_pose(data)
        turn_to(model, data, robot, math.atan2(point[1] - y, point[0] - x), max_ticks=min(TURN_TICKS, track.left()),
                until=track.tick, tick=self._tick)
        if not track.over():
            scan(model, data, robot, max_ticks=min(SCAN_TICKS, track.left()), until=track.tick, tick=self._tick)

    def _view(self, point) -> np.ndarray:
        """The free pose closest to a goal point that sees it (cached: goals repeat across episodes)."""
        key = tuple(np.round(np.asarray(point, dtype=float)[:2], 3))
        if key not in self._views:
            try:
                self._views[key] = self.grid.viewing_pose(point)
            except ValueError:  # a predicted point outside the house: the nearest reachable pose
                stand = self.grid.nearest_free(np.asarray(point, dtype=float)[:2])
                yaw = float(np.arctan2(point[1] - stand[1], point[0] - stand[0]))
                self._views[key] = np.array([stand[0], stand[1], yaw])
        return self._views[key]

    def _field_at_view(self, field_: np.ndarray, point) -> float:
        return self._field_at(field_, self._view(point))
