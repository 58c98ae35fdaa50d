"""The ObjNav protocol's episodes: which ones a habit has (a pure function of habit and seed), where the
robot starts, and the world each starts in."""

from __future__ import annotations

from pathlib import Path

from sim.dataset import ensure_split, home_path, load_home

import mujoco
import numpy as np

from eval.core.protocol import PAIRS_PER_TARGET, TARGETS_PER_HOME
from eval.core.records import EpisodeSpec
from eval.env.world import World
from robots.planner import OccupancyGrid

DRIVE_POSTURE = (0.35, 0.0, -0.45)  # torso up (camera at ~1.42 m), head tilted down: sees over table tops


def _path_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def shortest_to_target(grid: OccupancyGrid, start_xy, target_centre) -> float:
    """Geodesic length from the start to the nearest pose that views the target."""
    pose = grid.viewing_pose(target_centre, from_xy=start_xy)
    return _path_length(grid.plan(start_xy, pose[:2]))


def episode_specs(
    data: Path,
    habit: int,
    seed: int,
    episodes: int | None = None,
    workers: int = 1,
    split: str = "minival",
    seeds=None,
    homes: int | None = None,
) -> list[EpisodeSpec]:
    """The ObjNav protocol's episodes, a pure function of (habit, seed) and the homes: per home of `split`
    (or of `seeds`, homes of the split; the first `homes` of them when given), 5 targets x 5 (tau, tau_f)
    pairs and a random free start pose each, drawn from (seed, habit, home); the first `episodes` of them
    when given. Missing homes are generated first, on `workers` processes (`sim.dataset.ensure_split`)."""
    specs = []
    for home_seed in ensure_split(data, habit, split, workers, seeds, homes):
        record = load_home(home_path(data, habit, split, home_seed))
        rng = np.random.default_rng([seed, habit, home_seed])
        grid = OccupancyGrid.from_home(record.home)
        T, n_objects = record.assignment.shape
        targets = rng.choice(n_objects, size=min(TARGETS_PER_HOME, n_objects), replace=False)
        for target in sorted(int(t) for t in targets):
            for _ in range(PAIRS_PER_TARGET):
                tau = int(rng.integers(0, T - 1))
                tau_f = int(rng.integers(tau + 1, T))
                start = random_start(grid, rng)
                specs.append(EpisodeSpec(len(specs), habit, home_seed, target, tau, tau_f, start, split))
                if episodes is not None and len(specs) >= episodes:
                    return specs
    return specs


def random_start(grid: OccupancyGrid, rng: np.random.Generator) -> tuple[float, float, float]:
    """A start pose (x, y, yaw): the centre of a uniform free cell of the main component, a uniform heading."""
    free = np.argwhere(grid.components == grid.main_component)
    x, y = grid.raster.centres(free[rng.integers(len(free))][None])[0]
    return float(x), float(y), float(rng.uniform(-np.pi, np.pi))


def start_episode(world: World, record, spec: EpisodeSpec) -> None:
    """The world at the spec's tau_f, the robot at its start pose in the driving posture."""
    world.set_time(record, spec.tau_f)
    world.robot.set_base_pose(world.data, *spec.start)
    world.robot.set_posture(world.data, *DRIVE_POSTURE)
    mujoco.mj_forward(world.model, world.data)
