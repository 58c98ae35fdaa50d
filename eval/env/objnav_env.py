"""ObjNav as a `dm_env.Environment`: the protocol's homes, habits, robot, visibility rule and budget
behind a standard interface, for learned agents (`eval/env/gym_env.py` wraps it for Gymnasium).

    env = ObjNavEnvironment(data, habit=2)          # the protocol's episodes in order (seed 0)
    timestep = env.reset()                           # or env.reset(env.make_spec(home, target, tau, tau_f))
    while not timestep.last():
        timestep = env.step({"base": [0.3, 0.0], "head": [0.0, -0.45], "torso": [0.35]})

Each step is one 0.2 s control tick, as the scripted agent's. The world is at tau_f; the observation
holds what the agent may know: the scene at tau (receptacle and object boxes and classes, padded to
fixed sizes with class -1), the target's class, tau and tau_f, the robot's base pose and posture, the
head camera's RGB and depth at 160x120 (`images=False` leaves them out), and, when a `goals` function is
given, a method's ranked goals. An episode ends on success (the target seen within 1.25 m, the
protocol's rule: reward 1, discount 0) or after the 1000-tick budget (a truncation: discount 1).
`shaped=True` adds the decrease of the geodesic distance to the target's viewing pose (metres, on the
occupancy grid) to every reward. Stepping after the last step starts the next episode, as dm_env specifies.
`close()` is final: a closed environment's `reset` and `step` raise `EnvironmentClosedError`.

Actions: a dict of the action spec's arrays (or lists), or one flat array or list of the five values in
the spec's order (base v, omega; head pan, tilt; torso lift). A NaN, an infinity, a wrong shape or a
wrong key raises ValueError (nothing is applied); values outside
the bounds are clipped to them (base speeds to the PMB2 limits, head and torso to their joint ranges).
The base's acceleration limits then apply as for the scripted agent.
"""

from __future__ import annotations

from collections.abc import Callable

from sim.catalog import OBJECT_CLASSES, RECEPTACLE_CLASSES
from sim.dataset import home_path, load_home
from sim.homespec import MAX_OBJECTS, MAX_TOKENS

import dm_env
import numpy as np
from dm_env import specs

from eval.core.protocol import MAX_GOALS, STEP_BUDGET, Goal, Query, query_at
from eval.core.records import EpisodeSpec
from eval.env.episodes import episode_specs, random_start, shortest_to_target, start_episode
from eval.env.world import World
from robots.planner import OccupancyGrid
from robots.stepping import BaseCommand, HeadTarget, advance_tick
from robots.tiago import HEAD_PAN_RANGE, HEAD_TILT_RANGE, PMB2_LIMITS, TORSO_RANGE

MAX_RECEPTACLES = MAX_TOKENS  # receptacles + objects fit the scene's 32 tokens
ACTION_BOUNDS = {
    "base": ((PMB2_LIMITS.v_min, -PMB2_LIMITS.omega_max), (PMB2_LIMITS.v_max, PMB2_LIMITS.omega_max)),
    "head": ((HEAD_PAN_RANGE[0], HEAD_TILT_RANGE[0]), (HEAD_PAN_RANGE[1], HEAD_TILT_RANGE[1])),
    "torso": ((TORSO_RANGE[0],), (TORSO_RANGE[1],)),
}


ACTION_SIZE = sum(len(low) for low, _ in ACTION_BOUNDS.values())


class EnvironmentClosedError(RuntimeError):
    """`reset` or `step` on an environment after its `close()`."""


class ObjNavEnvironment(dm_env.Environment):
    def __init__(
        self,
        data,
        habit: int,
        seed: int = 0,
        episodes: list[EpisodeSpec] | None = None,
        images: bool = True,
        shaped: bool = False,
        goals: Callable[[Query, np.ndarray], list[Goal]] | None = None,
        budget: int = STEP_BUDGET,
    ):
        """`episodes`: what `reset()` walks through (default the protocol's for `habit` and `seed`);
        `goals(query, start_xy)`: a method's ranked goals for goal-conditioned agents."""
        self.data_root, self.habit = data, habit
        self.episodes = list(episodes) if episodes is not None else episode_specs(data, habit, seed)
        self.images, self.shaped, self.goals_of, self.budget = images, shaped, goals, budget
        self._next = 0
        self._home = None
        self.world: World | None = None
        self.grid: OccupancyGrid | None = None
        self.record = None
        self.spec: EpisodeSpec | None = None
        self.steps = 0
        self.seen = False
        self._done = True
        self._closed = False
        self._observation_spec = self._make_observation_spec()

    # ------------------------------------------------------------------------------------ episodes

    def reset(self, spec: EpisodeSpec | None = None) -> dm_env.TimeStep:
        """Start the next episode of the list, or `spec`."""
        self._check_open("reset")
        if spec is None:
            spec = self.episodes[self._next % len(self.episodes)]
            self._next += 1
        if self._home != (spec.habit, spec.home_seed):
            self._close_world()
            self.record = load_home(home_path(self.data_root, spec.habit, "val", spec.home_seed))
            self.world = World(self.record.home, (0.0, 0.0, 0.0))  # as the runner builds it: identical physics
            self.grid = OccupancyGrid.from_home(self.record.home)
            self._home = (spec.habit, spec.home_seed)
        world = self.world
        start_episode(world, self.record, spec)
        self.spec, self.steps, self._done = spec, 0, False
        self.query = query_at(
            self.record.home, spec.habit, self.record.assignment, self.record.boxes, spec.target, spec.tau, spec.tau_f
        )
        self.shortest_path = shortest_to_target(self.grid, spec.start[:2], self.target_centre)
        self.seen = world.visible(spec.target)
        self._goals = self._goal_array(self.goals_of(self.query, np.array(spec.start[:2]))) if self.goals_of else None
        if self.shaped:  # geodesic distances to the target's viewing pose, one field for the episode
            self._field = self.grid.distance_field(
                self.grid.viewing_pose(self.target_centre, from_xy=spec.start[:2])[:2]
            )
        self._distance = self._geodesic() if self.shaped else 0.0
        self._scene = self._scene_arrays()  # what the agent is told of tau: fixed for the episode
        return dm_env.restart(self._observation())

    def make_spec(self, home_seed: int, target: int, tau: int, tau_f: int, start=None, seed: int = 0) -> EpisodeSpec:
        """An episode of this habit given by home, target object, tau and tau_f; without `start`, a free start
        pose drawn from (seed, home, target, tau, tau_f). Pass it to `reset`."""
        if start is None:
            record = load_home(home_path(self.data_root, self.habit, "val", home_seed))
            start = random_start(
                OccupancyGrid.from_home(record.home),
                np.random.default_rng([seed, self.habit, home_seed, target, tau, tau_f]),
            )
        return EpisodeSpec(-1, self.habit, home_seed, target, tau, tau_f, tuple(float(v) for v in start))

    def step(self, action) -> dm_env.TimeStep:
        self._check_open("step")
        if self._done:
            return self.reset()
        base, head, torso = self._check(action)
        advance_tick(
            self.world.model, self.world.data, self.world.robot, BaseCommand(*base), HeadTarget(*head), float(torso[0])
        )
        return self._after_tick()

    def tick(self, base: BaseCommand, head: HeadTarget | None) -> dm_env.TimeStep:
        """One step from a scripted agent's command (`robots.stepping.Tick`): no head setpoint keeps
        the current one, the torso holds its setpoint."""
        robot, data = self.world.robot, self.world.data
        pan, tilt = (head.pan, head.tilt) if head is not None else robot.head_ctrl(data)
        return self.step({"base": [base.v, base.omega], "head": [pan, tilt], "torso": [robot.torso_ctrl(data)]})

    def close(self) -> None:
        """Free the world (MuJoCo, renderer); final: `reset` and `step` then raise. Closing twice is fine."""
        self._close_world()
        self._closed, self._done = True, True

    def _close_world(self) -> None:
        if self.world is not None:
            self.world.close()
            self.world, self._home = None, None

    def _check_open(self, call: str) -> None:
        if self._closed:
            raise EnvironmentClosedError(
                f"{call}() on a closed ObjNavEnvironment: close() is final; make a new environment"
            )

    @property
    def target_centre(self) -> np.ndarray:
        return self.record.boxes[self.spec.tau_f, self.spec.target, :3]

    # --------------------------------------------------------------------------------------- specs

    def observation_spec(self) -> dict:
        return self._observation_spec

    def action_spec(self) -> dict:
        return {
            name: specs.BoundedArray((len(low),), np.float64, np.array(low), np.array(high), name=name)
            for name, (low, high) in ACTION_BOUNDS.items()
        }

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, 0.0, 1.0, name="discount")

    def _make_observation_spec(self) -> dict:
        from eval.env.world import VisibilityConfig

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
        if self.images:
            spec["rgb"] = specs.Array((config.height, config.width, 3), np.uint8, name="rgb")
            spec["depth"] = specs.Array((config.height, config.width), np.float32, name="depth")
        if self.goals_of is not None:
            spec["goals"] = specs.Array((MAX_GOALS, 4), np.float32, name="goals")  # x, y, z, mass; zero rows pad
            spec["goal_count"] = specs.BoundedArray((), np.int32, 0, MAX_GOALS, name="goal_count")
        return spec

    # ----------------------------------------------------------------------------------- internals

    def _check(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(action, (np.ndarray, list, tuple)):
            action = self._split(action)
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

    @staticmethod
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

    def _after_tick(self) -> dm_env.TimeStep:
        self.steps += 1
        self.seen = self.seen or self.world.visible(self.spec.target)
        reward = 0.0
        if self.shaped:
            distance = self._geodesic()
            reward, self._distance = self._distance - distance, distance
        observation = self._observation()
        if self.seen:
            self._done = True
            return dm_env.termination(reward + 1.0, observation)
        if self.steps >= self.budget:
            self._done = True
            return dm_env.truncation(reward, observation, discount=1.0)
        return dm_env.transition(reward, observation)

    def _geodesic(self) -> float:
        return float(self._field[self.grid.raster.cell_of(self.world.robot.base_pose(self.world.data)[:2])])

    def _goal_array(self, goals: list[Goal]) -> np.ndarray:
        array = np.zeros((MAX_GOALS, 4), np.float32)
        for k, goal in enumerate(goals[:MAX_GOALS]):
            array[k, :3], array[k, 3] = goal.point[:3], 1.0 if goal.mass is None else goal.mass
        self._goal_count = min(len(goals), MAX_GOALS)
        return array

    def _scene_arrays(self) -> dict:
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
        scene = {
            "target_class": np.array(OBJECT_CLASSES.index(query.target_class), np.int32),
            "tau": np.array(query.tau, np.int32),
            "tau_f": np.array(query.tau_f, np.int32),
            "receptacle_boxes": receptacle_boxes,
            "receptacle_classes": receptacle_classes,
            "object_boxes": object_boxes,
            "object_classes": object_classes,
            "object_receptacles": object_receptacles,
        }
        return scene

    def _observation(self) -> dict:
        world = self.world
        observation = {
            "base_pose": world.robot.base_pose(world.data).astype(np.float64),
            "posture": world.robot.posture(world.data).astype(np.float64),
            "steps": np.array(self.steps, np.int32),
            **{name: array.copy() for name, array in self._scene.items()},  # agents keep what they are given
        }
        if self.images:
            observation["rgb"] = world.render("rgb")
            observation["depth"] = world.render("depth").astype(np.float32)
        if self._goals is not None:
            observation["goals"], observation["goal_count"] = self._goals, np.array(self._goal_count, np.int32)
        return observation
