"""The protocol's scripted agent (a method's goals -> planner -> pure pursuit -> scan) as an agent of
`ObjNavEnvironment`: the episode runner's own logic, with every control tick sent through the
environment's `step` (`tick` hands it the runner's command). Its episodes are `eval/objnav.py`'s,
row for row; the environment's own count of steps and its success signal agree with the row."""

from __future__ import annotations

import dm_env
import numpy as np

from eval.core.records import EpisodeResult, EpisodeSpec
from eval.env.runner import EpisodeRunner
from robots.stepping import Tick


class ScriptedAgent:
    def __init__(self, method, seed: int = 0):
        """`method`: any method of the registry (`eval.methods.build_method`); `seed`: as objnav's --seed."""
        self.method, self.seed = method, seed
        self._runner: EpisodeRunner | None = None
        self.last: dm_env.TimeStep | None = None

    def run(self, env, spec: EpisodeSpec | None = None, logger=None) -> EpisodeResult:
        """One episode of `env` (the next one, or `spec`): the row `eval/objnav.py` writes for it."""
        self.last = env.reset(spec)
        return self.follow(env, lambda base, head: self._step(env, base, head), logger)

    def follow(self, env, tick: Tick, logger=None) -> EpisodeResult:
        """The episode `env` has just started, every control tick handed to `tick(base, head)` (which steps
        `env`, at once or through whoever drives it: `eval.env.view.ScriptedPolicy`)."""
        if self._runner is None or self._runner.world is not env.world:
            self._runner = EpisodeRunner(env.record, world=env.world, grid=env.grid)
        self._runner.tick = tick
        rng = np.random.default_rng([self.seed, env.spec.habit, env.spec.index])
        return self._runner.run(env.spec, self.method, rng, logger=logger, budget=env.budget)

    def _step(self, env, base, head) -> None:
        if self.last is not None and self.last.last():
            raise RuntimeError("the scripted agent stepped past the end of its episode")
        self.last = env.tick(base, head)
