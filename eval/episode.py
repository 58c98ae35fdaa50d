"""One object-navigation episode: the world set to tau_f, the method's ranked goals, the robot driving
to a viewing pose of each in MuJoCo physics and scanning there, until the target is seen within the
success distance, the goals run out, or the step budget is spent. Every tick can be logged."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from eval.methods.base import Method, OnlineMethod, Query, query_at
from robots.controller import TICK_S
from robots.navigation import navigate, scan, turn_to
from robots.planner import OccupancyGrid
from sim.world import World

STEP_BUDGET = 1000
MAX_GOALS = 10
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
    goals: list = field(default_factory=list)  # [[x, y, z, mass], ...] as ranked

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


class EpisodeRunner:
    """Runs episodes of one home (the world and occupancy grid are built once per home)."""

    def __init__(self, record, world_start=(0.0, 0.0, 0.0)):
        self.record = record
        self.home = record.home
        self.grid = OccupancyGrid.from_home(self.home)
        self.world = World(self.home, world_start)
        self._views: dict[tuple, np.ndarray] = {}

    def close(self) -> None:
        self.world.close()

    def run(self, spec: EpisodeSpec, method: Method | OnlineMethod, rng: np.random.Generator,
            logger=None, budget: int = STEP_BUDGET, max_goals: int = MAX_GOALS) -> EpisodeResult:
        started = time.perf_counter()
        world, grid, record = self.world, self.grid, self.record
        model, data, robot = world.model, world.data, world.robot
        world.set_time(record, spec.tau_f)
        robot.set_base_pose(data, *spec.start)
        robot.set_posture(data, *DRIVE_POSTURE)
        mujoco.mj_forward(model, data)
        query = query_at(self.home, spec.habit, record.assignment, record.boxes, spec.target, spec.tau, spec.tau_f)
        target_centre = record.boxes[spec.tau_f, spec.target, :3]
        shortest = shortest_to_target(grid, spec.start[:2], target_centre)
        steps, travelled, seen = 0, 0.0, False
        last_xy = np.array(spec.start[:2])
        executed = [last_xy.copy()]

        def tick() -> bool:
            """After every control tick: log, accumulate the path, check visibility."""
            nonlocal steps, travelled, seen, last_xy
            steps += 1
            pose = robot.base_pose(data)
            travelled += float(np.linalg.norm(pose[:2] - last_xy))
            last_xy = pose[:2].copy()
            executed.append(last_xy)
            t = steps * TICK_S
            if logger is not None:
                logger.pose(t, *pose, camera_pose=(data.cam_xpos[robot.camera], data.cam_xmat[robot.camera]))
                logger.image(t, lambda: world.render("rgb"))
            seen = seen or world.visible(spec.target)
            return seen or steps >= budget

        if logger is not None:
            logger.metadata({"method": method.name, **asdict(spec), "target_class": query.target_class,
                             "shortest_path_m": shortest, "budget": budget,
                             "target_box_tau": record.boxes[spec.tau, spec.target].tolist(),
                             "target_box_tau_f": record.boxes[spec.tau_f, spec.target].tolist()})
            logger.scene(self.home, record.boxes[spec.tau_f], spec.target, 0.0)
            logger.pose(0.0, *robot.base_pose(data), camera_pose=(data.cam_xpos[robot.camera], data.cam_xmat[robot.camera]))
            logger.image(0.0, lambda: world.render("rgb"))
        online = isinstance(method, OnlineMethod)
        prediction = None if online else method.goals(query, np.array(spec.start[:2]), rng)
        ranked = [] if prediction is None else prediction.goals[:max_goals]
        if logger is not None and prediction is not None:
            samples = prediction.samples if prediction.samples is not None else np.zeros((0, 3))
            logger.predictions(0.0, samples, ranked)
        visited: list[int] = []
        found_depth, goals_visited, logged_goals = None, 0, []
        seen = world.visible(spec.target)
        for depth in range(1, max_goals + 1):
            if seen or steps >= budget:
                break
            if online:
                field_ = grid.distance_field(robot.base_pose(data)[:2])
                goal = method.next_goal(query, visited, lambda p: self._field_at_view(field_, p))
            else:
                goal = ranked[depth - 1] if depth <= len(ranked) else None
            if goal is None:
                break
            goals_visited = depth
            if goal.receptacle is not None:
                visited.append(goal.receptacle)
            if online and logger is not None:
                ranked.append(goal)
                logger.predictions(steps * TICK_S, np.zeros((0, 3)), ranked)
            logged_goals.append([*map(float, goal.point), float(goal.mass) if goal.mass is not None else None])
            pose = self._view(goal.point)
            robot.set_head_ctrl(data, *DRIVE_POSTURE[1:])
            if logger is not None:
                logger.event(steps * TICK_S, "info", f"goal {depth} started")
            navigation = navigate(model, data, robot, grid, pose[:2], max_ticks=budget - steps, until=tick)
            if logger is not None:
                logger.path(steps * TICK_S, f"planned_{depth}", navigation.planned)
                logger.event(steps * TICK_S, "info", f"goal {depth} reached" if navigation.reached()
                             else f"goal {depth}: stopped {navigation.end_error:.2f} m short")
            if seen or steps >= budget:
                found_depth = depth if seen else None
                break
            facing = math.atan2(goal.point[1] - robot.base_pose(data)[1], goal.point[0] - robot.base_pose(data)[0])
            turn_to(model, data, robot, facing, max_ticks=min(TURN_TICKS, budget - steps), until=tick)
            if not seen and steps < budget:
                scan(model, data, robot, max_ticks=min(SCAN_TICKS, budget - steps), until=tick)
            if seen:
                found_depth = depth
                break
        if seen and found_depth is None:
            found_depth = max(goals_visited, 1)  # seen from the start pose or on the way to the first goal
        failure = None if found_depth is not None else ("step_budget" if steps >= budget else "mode_exhaustion")
        result = EpisodeResult(spec, method.name, query.target_class, found_depth, steps, travelled, shortest,
                               failure, goals_visited, time.perf_counter() - started, goals=logged_goals)
        if logger is not None:
            logger.path(steps * TICK_S, "executed", np.array(executed))
            logger.event(steps * TICK_S, "info" if failure is None else "warning",
                         f"target seen at depth {found_depth}" if failure is None else f"failure: {failure}")
            logger.outcome({k: v for k, v in result.to_row().items() if k not in ("goals",)})
        return result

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
        cell = self.grid.raster.cell_of(self._view(point)[:2])
        return float(field_[cell])
