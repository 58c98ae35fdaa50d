"""Regulated pure pursuit along a planned path, with stuck detection and recovery.

Regulated pure pursuit (Macenski et al., 2023), per tick, from the pose (x, y, yaw):
  s      = arc length of the pose's projection on the path (searched ahead of the last value);
  L      = clip(|v| * lookahead_time, lookahead_min, lookahead_max); p = path point at s + L;
  kappa  = 2 y_p / |p|^2 with p in the robot frame (the arc through the robot and p);
  v      = cruise * min(1, r / r_min) for turn radius r = 1/|kappa| (slow down in tight turns),
           <= the speed that stops within the remaining arc d at deceleration a (`stopping_speed`),
           >= min_approach_speed, and lowered so that |v kappa| <= omega_max (keep the arc);
  omega  = v kappa; both then pass the acceleration rate limiter.
A heading error to p above `rotate_enter` turns the robot in place until it is below `rotate_exit`.
Stuck: over `stuck_ticks` the arc progress is below `stuck_progress` while the heading moved less
than `stuck_turn`, or the best progress has not improved for `stall_ticks`; the follower then backs
off (`backoff_distance` at `backoff_speed`) and reports NEEDS_REPLAN.
The paper's third regulation, slowing near obstacles, needs a cost map and is left to the planner's
inflation margin, which must cover the corner cutting (measured: 0.06 m on a right angle, up to
0.15 m on sharp reversals of a random polyline).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from robots.stepping import TICK_S, BaseCommand, Tick, limit_command, ticker
from robots.tiago import PMB2_LIMITS, BaseLimits, Robot

# ---------------------------------------------------------------------------------------------
# Pure maths


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex of an (N, 2) polyline, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


@dataclass(frozen=True)
class PathSegments:
    """One path's segments, computed once per path (a follower projects onto it every tick): the
    nearest point within a window of arc length, and the point at an arc length."""

    arcs: np.ndarray
    start: np.ndarray  # [n-1, 2] segment starts
    seg: np.ndarray  # [n-1, 2] segment vectors
    seg_len: np.ndarray
    denominator: np.ndarray  # squared lengths, floored
    xs: np.ndarray  # the path's coordinates, contiguous
    ys: np.ndarray

    @classmethod
    def of(cls, path: np.ndarray, arcs: np.ndarray) -> PathSegments:
        seg_len = np.diff(arcs)
        return cls(
            arcs,
            path[:-1],
            path[1:] - path[:-1],
            seg_len,
            np.maximum(seg_len**2, 1e-12),
            np.ascontiguousarray(path[:, 0]),
            np.ascontiguousarray(path[:, 1]),
        )

    def project(self, point: np.ndarray, s_low: float, s_high: float) -> float:
        """Arc length of the point of the path nearest to `point`, searched within [s_low, s_high]."""
        t = np.clip(np.einsum("ij,ij->i", point - self.start, self.seg) / self.denominator, 0.0, 1.0)
        s = np.clip(self.arcs[:-1] + t * self.seg_len, s_low, s_high)
        # Re-evaluate the clipped candidates so the search window is honoured exactly.
        nearest = np.stack([np.interp(s, self.arcs, self.xs), np.interp(s, self.arcs, self.ys)], axis=1)
        return float(s[np.argmin(np.linalg.norm(nearest - point, axis=1))])

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length s along the path (clamped to its ends)."""
        s = min(max(s, 0.0), self.arcs[-1])
        return np.array([np.interp(s, self.arcs, self.xs), np.interp(s, self.arcs, self.ys)])


def to_robot_frame(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """World point expressed in the frame of pose (x, y, yaw): x forward, y left."""
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def pursuit_curvature(local_point: np.ndarray) -> float:
    """Curvature of the arc from the robot (origin, heading +x) through a point in its frame."""
    distance_sq = float(local_point @ local_point)
    return 2.0 * float(local_point[1]) / distance_sq if distance_sq > 1e-12 else 0.0


def stopping_speed(distance: float, decel: float, dt: float) -> float:
    """Highest speed from which braking at `decel` stops within `distance`, allowing one tick dt
    of latency before the brake acts: the root of s^2 / (2 decel) + s dt = distance."""
    return decel * (math.sqrt(dt * dt + 2.0 * max(distance, 0.0) / decel) - dt)


def rotation_speed(heading_error: float, limits: BaseLimits, gain: float, dt: float) -> float:
    """Yaw rate for turning in place: proportional, capped, and slow enough to stop on target."""
    error = abs(heading_error)
    magnitude = min(limits.omega_max, gain * error, stopping_speed(error, limits.alpha, dt))
    return math.copysign(magnitude, heading_error)


# ---------------------------------------------------------------------------------------------
# Path following


class FollowStatus(enum.Enum):
    FOLLOWING = "following"
    ROTATING = "rotating"
    RECOVERING = "recovering"
    NEEDS_REPLAN = "needs_replan"
    ARRIVED = "arrived"
    OUT_OF_BUDGET = "out_of_budget"  # only from follow_path: the tick budget ran out


@dataclass(frozen=True)
class FollowerConfig:
    cruise_speed: float = 0.5
    lookahead_time: float = 1.0
    lookahead_min: float = 0.4
    lookahead_max: float = 0.9
    min_turn_radius: float = 0.6
    min_approach_speed: float = 0.05
    rotate_enter: float = 0.8
    rotate_exit: float = 0.1
    rotate_gain: float = 2.0
    goal_tolerance: float = 0.1
    projection_window: float = 1.0  # m of path searched ahead of the current progress
    stuck_ticks: int = 15
    stuck_progress: float = 0.1
    stuck_turn: float = 0.5
    stall_ticks: int = 50
    backoff_distance: float = 0.15
    backoff_speed: float = 0.15
    backoff_max_ticks: int = 15
    tick_s: float = TICK_S


def _check_path(path: np.ndarray) -> np.ndarray:
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
        raise ValueError(
            f"path must be a finite (N, 2) array of world points with N >= 2, got shape "
            f"{path.shape}; for a straight move pass [start, goal]"
        )
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
    path = path[keep]
    return path if len(path) >= 2 else np.vstack([path, path])


class PathFollower:
    """Regulated pure pursuit on one path; call `tick(pose)` once per control tick."""

    def __init__(
        self,
        path: np.ndarray,
        limits: BaseLimits = PMB2_LIMITS,
        config: FollowerConfig = FollowerConfig(),
        command: BaseCommand = BaseCommand(),
    ):
        self.limits = limits
        self.config = config
        self.command = command  # the last command: the rate limiter starts from it
        self.set_path(path)

    def set_path(self, path: np.ndarray) -> None:
        """Follow a new path (e.g. after a replan); the current command carries over."""
        self.path = _check_path(path)
        self.arcs = arc_lengths(self.path)
        self._segments = PathSegments.of(self.path, self.arcs)
        self.progress = 0.0
        self.status = FollowStatus.FOLLOWING
        self._history: deque[tuple[float, float]] = deque(maxlen=self.config.stuck_ticks + 1)
        self._best_progress = -math.inf
        self._ticks_since_best = 0
        self._backoff_start: np.ndarray | None = None
        self._backoff_ticks = 0

    @property
    def remaining(self) -> float:
        return float(self.arcs[-1] - self.progress)

    def tick(self, pose: np.ndarray) -> BaseCommand:
        """The command for the next tick from the current pose [x, y, yaw]; updates `status`."""
        pose = np.asarray(pose, dtype=float)
        if self.status in (FollowStatus.RECOVERING, FollowStatus.NEEDS_REPLAN):
            desired = self._recover(pose)
        else:
            desired = self._pursue(pose)
            if self.status is not FollowStatus.ARRIVED and self._stuck(pose):
                self.status = FollowStatus.RECOVERING
                self._backoff_start, self._backoff_ticks = pose[:2].copy(), 0
                desired = self._recover(pose)
        self.command = limit_command(desired, self.command, self.limits, self.config.tick_s)
        if self.status is FollowStatus.ARRIVED and self.command != BaseCommand():
            self.status = FollowStatus.FOLLOWING  # braking; arrived only once the command is zero
        return self.command

    def _pursue(self, pose: np.ndarray) -> BaseCommand:
        cfg = self.config
        self.progress = self._segments.project(pose[:2], self.progress, self.progress + cfg.projection_window)
        end = self.path[-1]
        if np.linalg.norm(end - pose[:2]) < cfg.goal_tolerance:
            self.status = FollowStatus.ARRIVED
            return BaseCommand()
        lookahead = min(max(abs(self.command.v) * cfg.lookahead_time, cfg.lookahead_min), cfg.lookahead_max)
        local = to_robot_frame(pose, self._segments.point_at(self.progress + lookahead))
        if self.remaining < lookahead:
            local = to_robot_frame(pose, end)
        heading_error = math.atan2(local[1], local[0])
        rotating = self.status is FollowStatus.ROTATING
        if abs(heading_error) > (cfg.rotate_exit if rotating else cfg.rotate_enter):
            self.status = FollowStatus.ROTATING
            return BaseCommand(0.0, rotation_speed(heading_error, self.limits, cfg.rotate_gain, cfg.tick_s))
        self.status = FollowStatus.FOLLOWING
        curvature = pursuit_curvature(local)
        v = cfg.cruise_speed
        if abs(curvature) > 1.0 / cfg.min_turn_radius:
            v *= 1.0 / (abs(curvature) * cfg.min_turn_radius)
        distance_left = max(self.remaining, float(np.linalg.norm(end - pose[:2])))
        v = min(v, stopping_speed(distance_left, self.limits.accel, cfg.tick_s))
        v = max(v, cfg.min_approach_speed)
        if abs(v * curvature) > self.limits.omega_max:
            v = self.limits.omega_max / abs(curvature)
        return BaseCommand(v, v * curvature)

    def _stuck(self, pose: np.ndarray) -> bool:
        cfg = self.config
        self._history.append((self.progress, float(pose[2])))
        if self.progress > self._best_progress + cfg.stuck_progress:
            self._best_progress, self._ticks_since_best = self.progress, 0
        else:
            self._ticks_since_best += 1
        if self._ticks_since_best >= cfg.stall_ticks:
            return True
        if len(self._history) <= cfg.stuck_ticks:
            return False
        progress = [p for p, _ in self._history]
        yaws = [y for _, y in self._history]
        turned = sum(abs(wrap_angle(b - a)) for a, b in zip(yaws, yaws[1:]))
        return progress[-1] - progress[0] < cfg.stuck_progress and turned < cfg.stuck_turn

    def _recover(self, pose: np.ndarray) -> BaseCommand:
        cfg = self.config
        if self.status is FollowStatus.RECOVERING:
            self._backoff_ticks += 1
            backed = float(np.linalg.norm(pose[:2] - self._backoff_start))
            if backed < cfg.backoff_distance and self._backoff_ticks <= cfg.backoff_max_ticks:
                return BaseCommand(-cfg.backoff_speed, 0.0)
            self.status = FollowStatus.NEEDS_REPLAN
        return BaseCommand()


@dataclass
class FollowResult:
    """What `follow_path` did: final status, and per tick the poses, commands and statuses."""

    status: FollowStatus
    replans: int
    poses: np.ndarray  # (ticks + 1, 3) [x, y, yaw], the first row before the first tick
    commands: np.ndarray  # (ticks, 2) commanded [v, omega]
    statuses: list[FollowStatus] = field(default_factory=list)
    max_penetration: float = 0.0  # deepest robot contact seen at the end of a tick (m)

    @property
    def ticks(self) -> int:
        return len(self.commands)

    @property
    def path_length(self) -> float:
        """Length of the executed base trajectory (m)."""
        return float(np.linalg.norm(np.diff(self.poses[:, :2], axis=0), axis=1).sum())


def follow_path(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot: Robot,
    path: np.ndarray,
    *,
    max_ticks: int,
    replan: Callable[[np.ndarray], np.ndarray | None] | None = None,
    max_replans: int = 3,
    limits: BaseLimits = PMB2_LIMITS,
    config: FollowerConfig = FollowerConfig(),
    until: Callable[[], bool] | None = None,
    tick: Tick | None = None,
) -> FollowResult:
    """Drive along `path` until arrival, a failed replan, `max_ticks` ticks, or `until()` is true
    after a tick (the episode's "target seen"). `tick` advances one control tick (default `ticker`).

    On NEEDS_REPLAN, `replan(pose)` is asked for a new path from the current pose (None: no path);
    without a callback, or after `max_replans`, the run ends with NEEDS_REPLAN.
    """
    tick = tick or ticker(model, data, robot, limits, config.tick_s)
    follower = PathFollower(path, limits, config, BaseCommand(*robot.base_ctrl(data)))
    poses, commands, statuses = [robot.base_pose(data)], [], []
    replans, penetration = 0, 0.0
    while len(commands) < max_ticks:
        pose = robot.base_pose(data)
        command = follower.tick(pose)
        if follower.status is FollowStatus.NEEDS_REPLAN:
            new_path = replan(pose) if replan is not None and replans < max_replans else None
            if new_path is None:
                break
            replans += 1
            follower.set_path(new_path)
            command = follower.tick(pose)
        if follower.status is FollowStatus.ARRIVED:
            break
        tick(command, None)
        poses.append(robot.base_pose(data))
        commands.append((command.v, command.omega))
        statuses.append(follower.status)
        penetration = max(penetration, robot.max_penetration(data))
        if until is not None and until():
            break
    status = follower.status
    if status not in (FollowStatus.ARRIVED, FollowStatus.NEEDS_REPLAN):
        status = FollowStatus.OUT_OF_BUDGET
    return FollowResult(status, replans, np.array(poses), np.array(commands).reshape(-1, 2), statuses, penetration)
