"""ObjNav for Gymnasium: `ObjNavEnvironment` behind `gymnasium.Env`, registered as
`FlowMapsSuite/ObjNav-v0` when this module is imported.

    import gymnasium, eval.env.gym_env
    env = gymnasium.make("FlowMapsSuite/ObjNav-v0", data="data", habit=2)
    observation, info = env.reset(seed=0)       # seed -> one of the protocol's episodes
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observation and action spaces are `Dict`s of the dm_env specs. `reset()` draws the episode from the
protocol's list with `np_random` (seeded by `reset(seed=s)`); `reset(options={"index": i})` takes the
i-th, `reset(options={"spec": EpisodeSpec})` a given one. `render()` returns the head camera's RGB frame.
`info` carries the episode spec, the steps and whether the target was seen.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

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

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        spec = options.get("spec")
        if spec is None:
            index = options.get("index")
            episodes = self.env.episodes
            spec = episodes[
                int(self.np_random.integers(len(episodes))) if index is None else int(index) % len(episodes)
            ]
        timestep = self.env.reset(spec)
        return self._observation(timestep), self._info()

    def step(self, action):
        timestep = self.env.step({name: np.asarray(value) for name, value in action.items()})
        terminated = timestep.last() and timestep.discount == 0.0
        truncated = timestep.last() and not terminated
        return self._observation(timestep), float(timestep.reward), bool(terminated), bool(truncated), self._info()

    def render(self):
        return self.env.world.render("rgb")

    def close(self):
        self.env.close()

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
