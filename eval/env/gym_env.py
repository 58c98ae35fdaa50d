"""ObjNav for Gymnasium: `ObjNavEnvironment` behind `gymnasium.Env`, registered as
`FlowMapsSuite/ObjNav-v0` when this module is imported.

    import gymnasium, eval.env.gym_env
    env = gymnasium.make("FlowMapsSuite/ObjNav-v0", data="data", habit=2)
    observation, info = env.reset(seed=0)       # seed -> one of the protocol's episodes
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observation and action spaces are `Dict`s of the dm_env specs. `reset()` draws the episode from the
protocol's list with `np_random` (seeded by `reset(seed=s)`); `reset(options={"index": i})` takes the
i-th (0 <= i < the number of episodes; else ValueError), `reset(options={"spec": EpisodeSpec})` a given one.
`render()` returns the head camera's RGB frame. `info` carries the episode spec, the steps and whether the
target was seen.

As Gymnasium's API has it: `step` before the first `reset`, or after an episode ended (terminated or
truncated), raises `gymnasium.error.ResetNeeded`; `close()` is final (`reset`, `step` and `render` then raise
`gymnasium.error.ClosedEnvironmentError`). An action is a dict of the action space (arrays or lists), or one
flat array or list of its five values in order (base v, omega; head pan, tilt; torso lift).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError, ResetNeeded

from eval.env.objnav_env import ObjNavEnvironment

ENV_ID = "FlowMapsSuite/ObjNav-v0"


def _space(spec) -> spaces.Space:
    if isinstance(spec, dict):
        return spaces.Dict({name: _space(value) for name, value in spec.items()})
    if isinstance(spec, specs.DiscreteArray):
        return spaces.Discrete(spec.num_values)
    dtype = np.dtype(spec.dtype)
    if isinstance(spec, specs.BoundedArray):
        low, high = np.broadcast_to(spec.minimum, spec.shape), np.broadcast_to(spec.maximum, spec.shape)
    elif np.issubdtype(dtype, np.integer):
        low, high = np.iinfo(dtype).min, np.iinfo(dtype).max
    else:
        low, high = -np.inf, np.inf
    if dtype == np.uint8:
        low, high = 0, 255
    return spaces.Box(low=low, high=high, shape=spec.shape, dtype=dtype)


class ObjNavGymEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}  # one step is a 0.2 s tick

    def __init__(self, data="data", habit: int = 2, seed: int = 0, render_mode: str | None = "rgb_array", **options):
        """`options`: those of `ObjNavEnvironment` (episodes, images, shaped, goals, budget)."""
        self.env = ObjNavEnvironment(data, habit, seed=seed, **options)
        self.render_mode = render_mode
        self.observation_space = _space(self.env.observation_spec())
        self.action_space = _space(self.env.action_spec())
        self._needs_reset = "Cannot call env.step() before calling env.reset()"
        self._closed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open("reset")
        super().reset(seed=seed)
        options = options or {}
        spec = options.get("spec")
        if spec is None:
            episodes = self.env.episodes
            index = options.get("index")
            if index is None:
                index = int(self.np_random.integers(len(episodes)))
            elif isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(episodes):
                raise ValueError(
                    f"options['index'] must be an episode index in 0..{len(episodes) - 1} "
                    f"({len(episodes)} episodes), got {index!r}"
                )
            spec = episodes[int(index)]
        timestep = self.env.reset(spec)
        self._needs_reset = None
        return self._observation(timestep), self._info()

    def step(self, action):
        self._check_open("step")
        if self._needs_reset:
            raise ResetNeeded(self._needs_reset)
        if isinstance(action, dict):
            action = {name: np.asarray(value) for name, value in action.items()}
        timestep = self.env.step(action)
        terminated = timestep.last() and timestep.discount == 0.0
        truncated = timestep.last() and not terminated
        if terminated or truncated:
            self._needs_reset = (
                f"Cannot call env.step() after the episode {'terminated' if terminated else 'was truncated'}; "
                "call env.reset() to start the next one"
            )
        return self._observation(timestep), float(timestep.reward), bool(terminated), bool(truncated), self._info()

    def render(self):
        self._check_open("render")
        if self.env.world is None:
            raise ResetNeeded("Cannot call env.render() before calling env.reset()")
        return self.env.world.render("rgb")

    def close(self):
        """Final: `reset`, `step` and `render` then raise ClosedEnvironmentError. Closing twice is fine."""
        self.env.close()
        self._closed = True

    def _check_open(self, call: str) -> None:
        if self._closed:
            raise ClosedEnvironmentError(f"Cannot call env.{call}() on a closed environment; make a new one")

    def _observation(self, timestep) -> dict:
        observation = dict(timestep.observation)
        for name in ("target_class", "goal_count"):
            if name in observation and isinstance(self.observation_space[name], spaces.Discrete):
                observation[name] = np.int64(observation[name])
        return observation

    def _info(self) -> dict:
        return {"spec": self.env.spec, "steps": self.env.steps, "seen": self.env.seen}


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="eval.env.gym_env:ObjNavGymEnv")
