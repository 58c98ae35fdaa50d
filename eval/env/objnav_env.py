"""ObjNav as a `dm_control.rl.control.Environment`: the protocol's homes, habits, robot, visibility rule and
budget behind a standard interface, for learned agents (`eval/env/gym_env.py` wraps it for Gymnasium).

    env = ObjNavEnvironment(data, habit=2)          # the protocol's episodes in order (seed 0)
    timestep = env.reset()                           # or env.reset(env.make_spec(home, target, tau, tau_f))
    while not timestep.last():
        timestep = env.step({"base": [0.3, 0.0], "head": [0.0, -0.45], "torso": [0.35]})

The task (`eval.env.objnav_task.ObjNavTask`: observations, actions, rewards, termination) runs on an
`ObjNavPhysics`, a `dm_control.mujoco.Physics` over the compiled home with the robot attached (a
`World`'s model and data, so the scripted agent's planner and the visibility test read the same state).
Each step is one 0.2 s control tick, as the scripted agent's: `control.Environment` steps the physics by
the tick's substeps, and `ObjNavPhysics.step` advances them as `robots.stepping.advance_tick` does: the
base setpoints ramp substep by substep at the PMB2 acceleration limits, the torso's at its speed, and
substeps where the robot cannot touch anything skip collision detection. A plain `Physics.step` holds one
control for all substeps, so it would change the episodes.

Stepping after the last step starts the next episode, as dm_env specifies; a new episode starts from
`Physics.reset` (`mj_resetData`) and then the spec's state, so it does not depend on the episodes before it.
`close()` is final: a closed environment's `reset` and `step` raise `EnvironmentClosedError`.
"""

from __future__ import annotations

from collections.abc import Callable

from sim.dataset import home_path, load_home

import dm_env
import numpy as np
from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control

from eval.core.protocol import STEP_BUDGET, Goal, Query
from eval.core.records import EpisodeSpec
from eval.env.episodes import episode_specs, random_start
from eval.env.objnav_task import POSTURE_JOINTS, EpisodeHome, ObjNavTask
from eval.env.world import World
from robots.planner import OccupancyGrid
from robots.stepping import TICK_S, BaseCommand, HeadTarget, advance_tick


class EnvironmentClosedError(RuntimeError):
    """`reset` or `step` on an environment after its `close()`."""


class ObjNavPhysics(mujoco.Physics):
    """The physics of one `World` (its MjData, wrapped); `step(n)` advances n substeps as one control tick of
    the robot under the command `set_command` gave (`robots.stepping.advance_tick`)."""

    @classmethod
    def of_world(cls, world: World) -> ObjNavPhysics:
        physics = cls(wrapper.MjData(world.data))
        physics._bind(world)
        return physics

    def load_world(self, world: World) -> None:
        """Move to another home's world (the data changes: dm_control's viewer follows it)."""
        self._reload_from_data(wrapper.MjData(world.data))
        self._bind(world)

    def _bind(self, world: World) -> None:
        self.world, self._command = world, None
        self._names = {}

    def joint_names(self, joints: tuple[str, ...]) -> list[str]:
        """The robot's joints (or servos) by their full names in the model."""
        if joints not in self._names:
            self._names[joints] = [self.world.robot.names.name(joint) for joint in joints]
        return self._names[joints]

    def set_command(self, base: BaseCommand, head: HeadTarget, torso: float) -> None:
        """The command the next `step` applies (the robot's counterpart of `set_control`)."""
        self._command = base, head, torso

    def step(self, nstep: int = 1) -> None:
        if self._command is None:
            raise RuntimeError("ObjNavPhysics.step before set_command: give the robot a command first")
        with self.check_invalid_state():
            advance_tick(
                self.model.ptr, self.data.ptr, self.world.robot, *self._command, tick_s=nstep * self.timestep()
            )


class ObjNavEnvironment(control.Environment):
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
        `goals(query, start_xy)`: a method's ranked goals for goal-conditioned agents (`ObjNavTask`).
        The first episode's home is loaded here; `reset` loads another when an episode needs it."""
        self.data_root, self.habit = data, habit
        self.episodes = list(episodes) if episodes is not None else episode_specs(data, habit, seed)
        self._next = 0
        self._closed = False
        task = ObjNavTask(images=images, shaped=shaped, goals=goals, budget=budget)
        self._home_key, self._home = None, None
        super().__init__(self._load(self.episodes[0], None), task, control_timestep=TICK_S)

    # ------------------------------------------------------------------------------------ episodes

    def reset(self, spec: EpisodeSpec | None = None) -> dm_env.TimeStep:
        """Start the next episode of the list, or `spec`."""
        self._check_open("reset")
        if spec is None:
            spec = self.episodes[self._next % len(self.episodes)]
            self._next += 1
        if self._home_key != (spec.habit, spec.home_seed):
            self._load(spec, self.physics)
        self.task.prepare(spec, self._home)
        return super().reset()

    def step(self, action) -> dm_env.TimeStep:
        self._check_open("step")
        return super().step(action)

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

    def command_action(self, base: BaseCommand, head: HeadTarget | None) -> dict[str, list[float]]:
        """A scripted agent's command (`robots.stepping.Tick`) as an action: no head setpoint keeps the
        current one, the torso holds its setpoint."""
        physics = self.physics
        torso, pan, tilt = physics.named.data.ctrl[physics.joint_names(POSTURE_JOINTS)]
        if head is not None:
            pan, tilt = head.pan, head.tilt
        return {"base": [base.v, base.omega], "head": [pan, tilt], "torso": [torso]}

    def tick(self, base: BaseCommand, head: HeadTarget | None) -> dm_env.TimeStep:
        """One step from a scripted agent's command (`command_action`)."""
        return self.step(self.command_action(base, head))

    def close(self) -> None:
        """Free the world (MuJoCo, renderers); final: `reset` and `step` then raise. Closing twice is fine."""
        if not self._closed:
            self.world.close()
            self.physics.free()
        self._closed = True

    def _load(self, spec: EpisodeSpec, physics: ObjNavPhysics | None) -> ObjNavPhysics:
        """The spec's home: its record and grid, and its world in `physics` (a new physics when None)."""
        record = load_home(home_path(self.data_root, spec.habit, spec.split, spec.home_seed))
        world = World(record.home, (0.0, 0.0, 0.0))  # as the runner builds it: identical physics
        if physics is None:
            physics = ObjNavPhysics.of_world(world)
        else:
            physics.world.close()
            physics.load_world(world)
        self._home_key, self._home = (
            (spec.habit, spec.home_seed),
            EpisodeHome(record, OccupancyGrid.from_home(record.home)),
        )
        return physics

    def _check_open(self, call: str) -> None:
        if self._closed:
            raise EnvironmentClosedError(
                f"{call}() on a closed ObjNavEnvironment: close() is final; make a new environment"
            )

    # ------------------------------------------------------------- the episode, as the task holds it

    @property
    def world(self) -> World:
        return self.physics.world

    @property
    def record(self):
        return self._home.record

    @property
    def grid(self) -> OccupancyGrid:
        return self._home.grid

    @property
    def spec(self) -> EpisodeSpec | None:
        return self.task.spec

    @property
    def steps(self) -> int:
        return self.task.steps

    @property
    def seen(self) -> bool:
        return self.task.seen

    @property
    def budget(self) -> int:
        return self.task.budget

    @property
    def query(self) -> Query:
        return self.task.query

    @property
    def shortest_path(self) -> float:
        return self.task.shortest_path

    @property
    def target_centre(self) -> np.ndarray:
        return self.task.target_centre
