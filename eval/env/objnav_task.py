"""The ObjNav task as a `dm_control.rl.control.Task`: what an episode starts from, what an action does, what
the agent observes, the reward and when an episode ends. `eval/env/objnav_env.py` runs it on the
physics of a compiled home (`ObjNavPhysics`).

The world is at tau_f; the observation holds what the agent may know: the scene at tau (receptacle and
object boxes and classes, padded to fixed sizes with class -1), the target's class, tau and tau_f, the
robot's base pose and posture (read by joint name), the head camera's RGB and depth at 160x120 (`images=False`
leaves them out), and, when a `goals` function is given, a method's ranked goals.

Rules: the target seen within 1.25 m (the protocol's visibility rule) gives reward 1 and ends the episode
with discount 0; the tick budget ends it with discount 1 (a truncation). The budget is the task's
termination and not `control.Environment`'s time limit, which would take precedence over a success on the
last tick (discount 1 instead of 0). `shaped=True` adds the decrease of the geodesic distance to the target's
viewing pose (metres, on the occupancy grid) to every reward.

Actions: a dict of the action spec's arrays (or lists), or one flat array or list of the five values in the
spec's order (base v, omega; head pan, tilt; torso lift). A NaN, an infinity, a wrong shape or a wrong key
raises ValueError (nothing is applied); values outside the bounds are clipped to them (base speeds to the
PMB2 limits, head and torso to their joint ranges). The base's acceleration limits then apply as for the
scripted agent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim.catalog import OBJECT_CLASSES, RECEPTACLE_CLASSES
from sim.homespec import MAX_OBJECTS, MAX_TOKENS

import numpy as np
from dm_control.rl import control
from dm_env import specs

from eval.core.protocol import MAX_GOALS, STEP_BUDGET, Goal, Query, query_at
from eval.core.records import EpisodeSpec
from eval.env.episodes import shortest_to_target, start_episode
from eval.env.world import VisibilityConfig
from robots.planner import OccupancyGrid
from robots.stepping import BaseCommand, HeadTarget
from robots.tiago import HEAD_PAN_RANGE, HEAD_TILT_RANGE, PMB2_LIMITS, TORSO_RANGE

MAX_RECEPTACLES = MAX_TOKENS  # receptacles + objects fit the scene's 32 tokens
ACTION_BOUNDS = {
    "base": ((PMB2_LIMITS.v_min, -PMB2_LIMITS.omega_max), (PMB2_LIMITS.v_max, PMB2_LIMITS.omega_max)),
    "head": ((HEAD_PAN_RANGE[0], HEAD_TILT_RANGE[0]), (HEAD_PAN_RANGE[1], HEAD_TILT_RANGE[1])),
    "torso": ((TORSO_RANGE[0],), (TORSO_RANGE[1],)),
}
ACTION_SIZE = sum(len(low) for low, _ in ACTION_BOUNDS.values())
BASE_JOINTS = ("base_x", "base_y", "base_yaw")  # the robot's joints (robots.tiago), without its prefix
POSTURE_JOINTS = ("torso_lift", "head_pan", "head_tilt")  # also the names of their servos


@dataclass(frozen=True)
class EpisodeHome:
    """What an episode needs of its home beside the physics: the home's record (trajectory, boxes) and its
    occupancy grid."""

    record: object
    grid: OccupancyGrid


def action_spec() -> dict[str, specs.BoundedArray]:
    return {
        name: specs.BoundedArray((len(low),), np.float64, np.array(low), np.array(high), name=name)
        for name, (low, high) in ACTION_BOUNDS.items()
    }


def observation_spec(images: bool, goals: bool) -> dict[str, specs.Array]:
    config = VisibilityConfig()
    spec = {
        "base_pose": specs.Array((3,), np.float64, name="base_pose"),  # x, y, yaw
        "posture": specs.Array((3,), np.float64, name="posture"),  # torso lift, head pan, head tilt
        "target_class": specs.DiscreteArray(len(OBJECT_CLASSES), np.int32, name="target_class"),
        "tau": specs.Array((), np.int32, name="tau"),
        "tau_f": specs.Array((), np.int32, name="tau_f"),
        "steps": specs.Array((), np.int32, name="steps"),
        "receptacle_boxes": specs.Array((MAX_RECEPTACLES, 6), np.float32, name="receptacle_boxes"),
        "receptacle_classes": specs.BoundedArray(
            (MAX_RECEPTACLES,), np.int32, -1, len(RECEPTACLE_CLASSES) - 1, name="receptacle_classes"
        ),
        "object_boxes": specs.Array((MAX_OBJECTS, 6), np.float32, name="object_boxes"),
        "object_classes": specs.BoundedArray(
            (MAX_OBJECTS,), np.int32, -1, len(OBJECT_CLASSES) - 1, name="object_classes"
        ),
        "object_receptacles": specs.BoundedArray(
            (MAX_OBJECTS,), np.int32, -1, MAX_RECEPTACLES - 1, name="object_receptacles"
        ),
    }
    if images:
        spec["rgb"] = specs.Array((config.height, config.width, 3), np.uint8, name="rgb")
        spec["depth"] = specs.Array((config.height, config.width), np.float32, name="depth")
    if goals:
        spec["goals"] = specs.Array((MAX_GOALS, 4), np.float32, name="goals")  # x, y, z, mass; zero rows pad
        spec["goal_count"] = specs.BoundedArray((), np.int32, 0, MAX_GOALS, name="goal_count")
    return spec


def check_action(action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(base, head, torso) of an action, clipped to the bounds; a ValueError in one line for a malformed one."""
    if isinstance(action, (np.ndarray, list, tuple)):
        action = _split(action)
    if not isinstance(action, dict) or set(action) != set(ACTION_BOUNDS):
        raise ValueError(
            f"an action is a dict with keys {sorted(ACTION_BOUNDS)}, got "
            f"{sorted(action) if isinstance(action, dict) else type(action).__name__}"
        )
    values = []
    for name, (low, high) in ACTION_BOUNDS.items():
        value = np.asarray(action[name], dtype=np.float64)
        if value.shape != (len(low),):
            raise ValueError(f"action {name!r} must have shape ({len(low)},), got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"action {name!r} is not finite: {value.tolist()}")
        values.append(np.clip(value, low, high))
    return tuple(values)


def _split(action) -> dict:
    """A flat action (array, list or tuple of the five values in the spec's order) as the spec's dict."""
    try:
        flat = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"an action is a dict with keys {sorted(ACTION_BOUNDS)} or an array of {ACTION_SIZE} numbers, "
            f"got {action!r}"
        ) from None
    if flat.shape != (ACTION_SIZE,):
        raise ValueError(
            f"an action is a dict with keys {sorted(ACTION_BOUNDS)} or an array of shape ({ACTION_SIZE},) "
            f"(base v, omega; head pan, tilt; torso lift), got shape {flat.shape}"
        )
    parts, start = {}, 0
    for name, (low, _) in ACTION_BOUNDS.items():
        parts[name], start = flat[start : start + len(low)], start + len(low)
    return parts


def base_pose(physics) -> np.ndarray:
    """The robot's [x, y, yaw] (yaw wrapped to [-pi, pi)), read by joint name."""
    pose = physics.named.data.qpos[physics.joint_names(BASE_JOINTS)].copy()
    pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return pose


class ObjNavTask(control.Task):
    """One ObjNav episode at a time on an `ObjNavPhysics`: `prepare(spec, home)` names it, then
    `control.Environment.reset` starts it (`initialize_episode`)."""

    def __init__(
        self,
        images: bool = True,
        shaped: bool = False,
        goals: Callable[[Query, np.ndarray], list[Goal]] | None = None,
        budget: int = STEP_BUDGET,
    ):
        """`goals(query, start_xy)`: a method's ranked goals for goal-conditioned agents."""
        self.images, self.shaped, self.goals_of, self.budget = images, shaped, goals, budget
        self._observation_spec = observation_spec(images, goals is not None)
        self.spec: EpisodeSpec | None = None
        self.home: EpisodeHome | None = None
        self.steps, self.seen, self.distance, self._reward = 0, False, 0.0, 0.0

    def prepare(self, spec: EpisodeSpec, home: EpisodeHome) -> None:
        """The episode the next `initialize_episode` starts."""
        self.spec, self.home = spec, home

    @property
    def target_centre(self) -> np.ndarray:
        return self.home.record.boxes[self.spec.tau_f, self.spec.target, :3]

    # ----------------------------------------------------------------------------------- lifecycle

    def initialize_episode(self, physics) -> None:
        """The world at the spec's tau_f, the robot at its start in the driving posture (`start_episode`)."""
        spec, record, grid, world = self.spec, self.home.record, self.home.grid, physics.world
        start_episode(world, record, spec)
        self.steps = 0
        self.query = query_at(
            record.home, spec.habit, record.assignment, record.boxes, spec.target, spec.tau, spec.tau_f
        )
        self.shortest_path = shortest_to_target(grid, spec.start[:2], self.target_centre)
        self.seen = world.visible(spec.target)
        self._goals = self._goal_array(self.goals_of(self.query, np.array(spec.start[:2]))) if self.goals_of else None
        if self.shaped:  # geodesic distances to the target's viewing pose, one field for the episode
            self._field = grid.distance_field(grid.viewing_pose(self.target_centre, from_xy=spec.start[:2])[:2])
        self.distance = self._geodesic(physics) if self.shaped else 0.0
        self._scene = self._scene_arrays()  # what the agent is told of tau: fixed for the episode

    def before_step(self, action, physics) -> None:
        base, head, torso = check_action(action)
        physics.set_command(BaseCommand(*base), HeadTarget(*head), float(torso[0]))

    def after_step(self, physics) -> None:
        self.steps += 1
        self.seen = self.seen or physics.world.visible(self.spec.target)
        reward = 0.0
        if self.shaped:
            distance = self._geodesic(physics)
            reward, self.distance = self.distance - distance, distance
        self._reward = reward + 1.0 if self.seen else reward

    def get_reward(self, physics) -> float:
        return self._reward

    def get_termination(self, physics) -> float | None:
        if self.seen:
            return 0.0
        if self.steps >= self.budget:
            return 1.0
        return None

    # --------------------------------------------------------------------------------------- specs

    def action_spec(self, physics) -> dict[str, specs.BoundedArray]:
        return action_spec()

    def observation_spec(self, physics) -> dict[str, specs.Array]:
        return self._observation_spec

    def get_observation(self, physics) -> dict[str, np.ndarray]:
        observation = {
            "base_pose": base_pose(physics),
            "posture": physics.named.data.qpos[physics.joint_names(POSTURE_JOINTS)].copy(),
            "steps": np.array(self.steps, np.int32),
            **{name: array.copy() for name, array in self._scene.items()},  # agents keep what they are given
        }
        if self.images:
            observation["rgb"] = physics.world.render("rgb")
            observation["depth"] = physics.world.render("depth").astype(np.float32)
        if self._goals is not None:
            observation["goals"], observation["goal_count"] = self._goals, np.array(self._goal_count, np.int32)
        return observation

    # ----------------------------------------------------------------------------------- internals

    def _geodesic(self, physics) -> float:
        return float(self._field[self.home.grid.raster.cell_of(base_pose(physics)[:2])])

    def _goal_array(self, goals: list[Goal]) -> np.ndarray:
        array = np.zeros((MAX_GOALS, 4), np.float32)
        for k, goal in enumerate(goals[:MAX_GOALS]):
            array[k, :3], array[k, 3] = goal.point[:3], 1.0 if goal.mass is None else goal.mass
        self._goal_count = min(len(goals), MAX_GOALS)
        return array

    def _scene_arrays(self) -> dict[str, np.ndarray]:
        query = self.query
        home = query.home
        receptacle_boxes = np.zeros((MAX_RECEPTACLES, 6), np.float32)
        receptacle_classes = np.full(MAX_RECEPTACLES, -1, np.int32)
        for r in home.receptacles:
            receptacle_boxes[r.index] = r.box
            receptacle_classes[r.index] = RECEPTACLE_CLASSES.index(r.cls)
        object_boxes = np.zeros((MAX_OBJECTS, 6), np.float32)
        object_classes = np.full(MAX_OBJECTS, -1, np.int32)
        object_receptacles = np.full(MAX_OBJECTS, -1, np.int32)
        n = len(home.objects)
        object_boxes[:n] = query.object_boxes
        object_classes[:n] = [OBJECT_CLASSES.index(o.cls) for o in home.objects]
        object_receptacles[:n] = query.assignment
        return {
            "target_class": np.array(OBJECT_CLASSES.index(query.target_class), np.int32),
            "tau": np.array(query.tau, np.int32),
            "tau_f": np.array(query.tau_f, np.int32),
            "receptacle_boxes": receptacle_boxes,
            "receptacle_classes": receptacle_classes,
            "object_boxes": object_boxes,
            "object_classes": object_classes,
            "object_receptacles": object_receptacles,
        }
