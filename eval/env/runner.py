"""One object-navigation episode: the world set to tau_f, the robot driving to each goal the search gives
(a viewing pose of the goal, in MuJoCo physics) and scanning there, until the target is seen within the
success distance, the search has nowhere left to go or the step budget is spent. Every tick can be logged."""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from eval.core.protocol import STEP_BUDGET, Goal, nearest_receptacle, query_at
from eval.core.records import EpisodeResult, EpisodeSpec
from eval.env.episodes import DRIVE_POSTURE, shortest_to_target, start_episode
from eval.env.search import Search, search_for
from eval.env.world import World
from eval.logs.interface import EpisodeLog, NullLogger
from robots.navigation import navigate, scan, turn_to
from robots.planner import OccupancyGrid
from robots.stepping import TICK_S

TURN_TICKS = 40
SCAN_TICKS = 60


@dataclass
class Track:
    """What an episode accumulates tick by tick: steps, the executed path, whether the target was seen."""

    world: World
    target: int
    budget: int
    logger: EpisodeLog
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
        self.logger.pose(
            t, *robot.base_pose(data), camera_pose=(data.cam_xpos[robot.camera], data.cam_xmat[robot.camera])
        )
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

    def __init__(
        self,
        record,
        world_start=(0.0, 0.0, 0.0),
        view_width: int | None = None,
        world: World | None = None,
        grid: OccupancyGrid | None = None,
        tick=None,
    ):
        """`view_width`: the width of the logged camera images (default: the visibility render's).
        `world`, `grid`, `tick`: run in a world and grid built elsewhere and advance each control tick
        with `tick(base, head)` (an environment's step) instead of `robots.stepping.advance_tick`."""
        self.record = record
        self.home = record.home
        self.grid = grid or OccupancyGrid.from_home(self.home)
        self.world = world or World(self.home, world_start, view_width=view_width)
        self.tick = tick
        self._views: dict[tuple, np.ndarray] = {}
        self._fields: dict[tuple, np.ndarray] = {}  # geodesic distance fields from viewing poses

    def close(self) -> None:
        self.world.close()

    def run(
        self,
        spec: EpisodeSpec,
        method,
        rng: np.random.Generator,
        logger: EpisodeLog | None = None,
        budget: int = STEP_BUDGET,
        metadata: dict | None = None,
        search: Search | None = None,
    ) -> EpisodeResult:
        """One episode of `method` under `search` (`eval.env.search`; default the paper's search for this
        method, `search_for(method)`); `metadata` is added to the logged episode metadata (the run's
        provenance)."""
        started = time.perf_counter()
        record, logger = self.record, logger or NullLogger()
        search = search or search_for(method)
        query = query_at(self.home, spec.habit, record.assignment, record.boxes, spec.target, spec.tau, spec.tau_f)
        shortest = self._reset(spec)
        track = Track(self.world, spec.target, budget, logger, executed=[np.array(spec.start[:2])])
        logger.metadata(
            {
                "method": method.name,
                **asdict(spec),
                "target_class": query.target_class,
                "shortest_path_m": shortest,
                "budget": budget,
                "target_box_tau": record.boxes[spec.tau, spec.target].tolist(),
                "target_box_tau_f": record.boxes[spec.tau_f, spec.target].tolist(),
                **(metadata or {}),
            }
        )
        logger.scene(self.home, record.boxes[spec.tau_f], spec.target, 0.0)
        track.log_pose(0.0)
        found_depth, goals_visited, goals = search.run(self, query, method, rng, track)
        if track.seen and found_depth is None:
            found_depth = max(goals_visited, 1)  # seen from the start pose or on the way to the first goal
        failure = None if found_depth is not None else ("step_budget" if track.steps >= budget else "mode_exhaustion")
        result = EpisodeResult(
            spec,
            method.name,
            query.target_class,
            found_depth,
            track.steps,
            track.travelled,
            shortest,
            failure,
            goals_visited,
            time.perf_counter() - started,
            goals=self._goal_rows(goals, goals_visited),
            notes=track.notes,
        )
        logger.path(track.time, "executed", np.array(track.executed))
        logger.event(
            track.time,
            "info" if failure is None else "warning",
            f"target seen at depth {found_depth}" if failure is None else f"failure: {failure}",
        )
        logger.outcome(result.to_row())
        return result

    def _reset(self, spec: EpisodeSpec) -> float:
        """The world at tau_f, the robot at the start in its driving posture; the shortest path's length."""
        start_episode(self.world, self.record, spec)
        return shortest_to_target(self.grid, spec.start[:2], self.record.boxes[spec.tau_f, spec.target, :3])

    def view_field(self, view: np.ndarray) -> np.ndarray:
        key = tuple(np.round(view[:2], 3))
        if key not in self._fields:
            self._fields[key] = self.grid.distance_field(view[:2])
        return self._fields[key]

    def field_at(self, field_: np.ndarray, view: np.ndarray) -> float:
        return float(field_[self.grid.raster.cell_of(view[:2])])

    def _goal_rows(self, ranked: list[Goal], goals_visited: int) -> list[dict]:
        return [
            {
                "rank": rank,
                "point": [float(v) for v in goal.point],
                "mass": None if goal.mass is None else float(goal.mass),
                "receptacle": goal.receptacle,
                "visited": rank <= goals_visited,
            }
            for rank, goal in enumerate(self.located(ranked), start=1)
        ]

    @staticmethod
    def add_notes(track: Track, notes: dict | None) -> None:
        """A method's notes into the row; its LLM exchanges (notes["llm"], a list) onto the log's LLM topic."""
        for name, note in (notes or {}).items():
            if name == "llm":
                track.notes.setdefault("llm", []).extend(note)
                for entry in note:
                    track.logger.llm(track.time, entry)
            else:
                track.notes[name] = note
                track.logger.event(track.time, "info", f"{name}: {json.dumps(note)}")

    def located(self, goals: list) -> list[Goal]:
        """The goals with a receptacle each: the method's, else the one whose top is nearest the point."""
        return [
            goal
            if goal.receptacle is not None
            else Goal(goal.point, goal.mass, nearest_receptacle(self.home, goal.point))
            for goal in goals
        ]

    def next_online_goal(self, query, method, visited: list[int]):
        field_ = self.grid.distance_field(self.world.robot.base_pose(self.world.data)[:2])
        return method.next_goal(query, visited, lambda p: self._field_at_view(field_, p))

    def visit(self, point, depth: int, track: Track, abandon=None) -> None:
        """Drive to the pose that views a goal point, turn to face it and scan, each until the episode ends
        (or, on the way, until `abandon()`: the belief search's goal emptied by what the camera saw)."""
        model, data, robot, logger = self.world.model, self.world.data, self.world.robot, track.logger
        pose = self.view(point)
        robot.set_head_ctrl(data, *DRIVE_POSTURE[1:])
        logger.event(track.time, "info", f"goal {depth} started")
        until = track.tick if abandon is None else (lambda: track.tick() or abandon())
        navigation = navigate(
            model, data, robot, self.grid, pose[:2], max_ticks=track.left(), until=until, tick=self.tick
        )
        if abandon is not None and not track.over() and abandon():
            logger.event(track.time, "info", f"goal {depth} abandoned: seen empty on the way")
            return
        logger.path(track.time, f"planned_{depth}", navigation.planned)
        logger.event(
            track.time,
            "info",
            f"goal {depth} reached"
            if navigation.reached()
            else f"goal {depth}: stopped {navigation.end_error:.2f} m short",
        )
        if track.over():
            return
        x, y, _ = robot.base_pose(data)
        turn_to(
            model,
            data,
            robot,
            math.atan2(point[1] - y, point[0] - x),
            max_ticks=min(TURN_TICKS, track.left()),
            until=track.tick,
            tick=self.tick,
        )
        if not track.over():
            scan(model, data, robot, max_ticks=min(SCAN_TICKS, track.left()), until=track.tick, tick=self.tick)

    def view(self, point) -> np.ndarray:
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
        return self.field_at(field_, self.view(point))
