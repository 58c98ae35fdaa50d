"""Plan and follow in one call: a simplified grid path to a goal, followed in MuJoCo physics with
replanning when stuck, then turning in place to face a point and the scan at a goal.

`navigate` is what an episode does per goal; `reached` measures arrival against the planner's end
point (the goal itself, or the nearest free cell when the goal was not free).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robots.follower import FollowerConfig, FollowResult, follow_path, rotation_speed, wrap_angle
from robots.planner import OccupancyGrid
from robots.scan import Scan, ScanConfig
from robots.stepping import TICK_S, BaseCommand, Tick, limit_command, ticker
from robots.tiago import PMB2_LIMITS, Robot

ARRIVAL_TOLERANCE = 0.25  # m, robot axis to the planner's end point


@dataclass
class Navigation:
    """One goal: the planned path (first plan) and what following it did."""

    goal: np.ndarray  # (x, y) asked for
    planned: np.ndarray  # (N, 2) simplified path; planned[-1] is the planner's end point
    follow: FollowResult

    @property
    def planned_length(self) -> float:
        return float(np.linalg.norm(np.diff(self.planned, axis=0), axis=1).sum())

    @property
    def end_error(self) -> float:
        """Distance (m) from the final base position to the nearer of the goal and the planner's end."""
        final = self.follow.poses[-1, :2]
        return float(min(np.linalg.norm(final - self.goal), np.linalg.norm(final - self.planned[-1])))

    def reached(self, tolerance: float = ARRIVAL_TOLERANCE) -> bool:
        return self.end_error <= tolerance


def navigate(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot: Robot,
    grid: OccupancyGrid,
    goal_xy,
    *,
    max_ticks: int = 1000,
    max_replans: int = 5,
    config: FollowerConfig = FollowerConfig(),
    until=None,
    tick: Tick | None = None,
) -> Navigation:
    """Plan from the robot's pose to `goal_xy` and follow, replanning from the current pose when stuck;
    `until()` (checked after every tick) ends the drive early; `tick` advances one control tick."""
    goal = np.asarray(goal_xy, dtype=float)[:2]
    path = grid.plan(robot.base_pose(data)[:2], goal)
    result = follow_path(
        model,
        data,
        robot,
        path,
        max_ticks=max_ticks,
        max_replans=max_replans,
        config=config,
        replan=lambda pose: grid.plan(pose[:2], path[-1]),
        until=until,
        tick=tick,
    )
    return Navigation(goal, path, result)


def turn_to(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot: Robot,
    yaw: float,
    *,
    max_ticks: int = 50,
    tolerance: float = 0.05,
    until=None,
    tick: Tick | None = None,
) -> int:
    """Turn in place to `yaw` under the base limits and stop; returns the ticks used (<= max_ticks).
    `until()` (checked after every tick) ends the turn early; `tick` advances one control tick."""
    tick = tick or ticker(model, data, robot)
    command = BaseCommand(*robot.base_ctrl(data))
    for used in range(max_ticks):
        if used and until is not None and until():
            return used
        error = wrap_angle(yaw - float(robot.base_pose(data)[2]))
        if abs(error) <= tolerance and command == BaseCommand():
            return used
        desired = BaseCommand(0.0, rotation_speed(error, PMB2_LIMITS, 2.0, TICK_S) if abs(error) > tolerance else 0.0)
        command = limit_command(desired, command, PMB2_LIMITS, TICK_S)
        tick(command, None)
    return max_ticks


def scan(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot: Robot,
    config: ScanConfig = ScanConfig(),
    max_ticks: int = 100,
    until=None,
    tick: Tick | None = None,
) -> list[np.ndarray]:
    """Run the scan behaviour at the current pose; returns the base pose after every tick.
    `until()` (checked after every tick) ends the scan early; `tick` advances one control tick."""
    tick = tick or ticker(model, data, robot)
    behaviour = Scan(float(robot.base_pose(data)[2]), config=config, command=BaseCommand(*robot.base_ctrl(data)))
    poses = []
    for _ in range(max_ticks):
        step = behaviour.next(robot.base_pose(data))
        if step is None:
            break
        tick(step[0], step[1])
        poses.append(robot.base_pose(data))
        if until is not None and until():
            break
    return poses
