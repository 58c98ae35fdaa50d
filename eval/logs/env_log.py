"""MCAP logs of any agent's episodes in the environment: `LoggedEnvironment` wraps an
`ObjNavEnvironment` (a `gymnasium` `ObjNavGymEnv` exposes it as `.env`) and writes one log per
episode with the ObjNav logs' topics (`eval/logs/writer.py`), so `eval/inspect_log.py` and the episode
video work on a learned agent's episodes.

    env = LoggedEnvironment(ObjNavEnvironment(data, habit=2), "outputs/agent_logs")
    timestep = env.reset()          # opens outputs/agent_logs/episode_<index>.mcap
    ...                             # every step logs the pose and (every image_every-th) the camera
                                    # the last step writes the path, the outcome, and closes the file

The outcome has the ObjNav row's fields; `found_depth` is 1 for a success (a learned agent has no
ranked goals), `failure` "step_budget" otherwise.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import dm_env
import numpy as np

from eval.logs.writer import EpisodeLogger
from robots.stepping import TICK_S


class LoggedEnvironment(dm_env.Environment):
    def __init__(self, env, out: str | Path, image_every: int = 5):
        self.env, self.out, self.image_every = env, Path(out), image_every
        self._logger: EpisodeLogger | None = None
        self._path: list[np.ndarray] = []
        self.logs: list[Path] = []

    def reset(self, spec=None) -> dm_env.TimeStep:
        self._finish(None)
        timestep = self.env.reset(spec)
        spec, world = self.env.spec, self.env.world
        path = self.out / f"episode_{spec.index:04d}.mcap"
        self._logger = EpisodeLogger(path, image_every=self.image_every, overwrite=True)
        self._logger.metadata(
            {
                "method": "agent",
                **asdict(spec),
                "target_class": self.env.query.target_class,
                "shortest_path_m": self.env.shortest_path,
                "budget": self.env.budget,
                "target_box_tau": self.env.record.boxes[spec.tau, spec.target].tolist(),
                "target_box_tau_f": self.env.record.boxes[spec.tau_f, spec.target].tolist(),
            }
        )
        self._logger.scene(self.env.record.home, self.env.record.boxes[spec.tau_f], spec.target, 0.0)
        self._path = [world.robot.base_pose(world.data)[:2].copy()]
        self._log_pose(0.0)
        self.logs.append(path)
        return timestep

    def step(self, action) -> dm_env.TimeStep:
        if self._logger is None:
            return self.reset()
        timestep = self.env.step(action)
        if timestep.first():  # the environment started a new episode itself
            self._finish(None)
            return timestep
        world = self.env.world
        self._path.append(world.robot.base_pose(world.data)[:2].copy())
        self._log_pose(self.env.steps * TICK_S)
        if timestep.last():
            self._finish(timestep)
        return timestep

    def _log_pose(self, t: float) -> None:
        data, robot = self.env.world.data, self.env.world.robot
        self._logger.pose(
            t, *robot.base_pose(data), camera_pose=(data.cam_xpos[robot.camera], data.cam_xmat[robot.camera])
        )
        self._logger.image(t, self.env.world.render_view)

    def _finish(self, timestep) -> None:
        if self._logger is None:
            return
        t, seen = self.env.steps * TICK_S, self.env.seen
        executed = np.array(self._path)
        length = float(np.linalg.norm(np.diff(executed, axis=0), axis=1).sum()) if len(executed) > 1 else 0.0
        self._logger.path(t, "executed", executed)
        self._logger.event(
            t,
            "info" if seen else "warning",
            "target seen" if seen else ("failure: step_budget" if timestep is not None else "episode left unfinished"),
        )
        self._logger.outcome(
            {
                "method": "agent",
                **asdict(self.env.spec),
                "target_class": self.env.query.target_class,
                "found_depth": 1 if seen else None,
                "steps": self.env.steps,
                "path_length": length,
                "shortest_path": self.env.shortest_path,
                "failure": None if seen else "step_budget",
                "goals_visited": 0,
                "goals": [],
            }
        )
        self._logger.close()
        self._logger = None

    def close(self) -> None:
        self._finish(None)
        self.env.close()

    def observation_spec(self):
        return self.env.observation_spec()

    def action_spec(self):
        return self.env.action_spec()

    def reward_spec(self):
        return self.env.reward_spec()

    def discount_spec(self):
        return self.env.discount_spec()
