"""Episodes: the protocol's episode list, the runner's search and viewing poses."""

from sim.dataset import home_path, load_home

import numpy as np

from eval.core.records import EpisodeSpec
from eval.env.episodes import episode_specs
from eval.env.runner import EpisodeRunner
from eval.methods.priors import OraclePosterior


def test_protocol_episodes_are_deterministic(data_root):
    a = episode_specs(data_root, 1, seed=0)
    b = episode_specs(data_root, 1, seed=0)
    assert a == b and len(a) == 50  # two minival homes here: 5 targets x 5 pairs each
    assert all(0 <= s.tau < s.tau_f <= 671 for s in a)
    assert episode_specs(data_root, 1, seed=1) != a


def test_oracle_finds_a_visible_target_at_depth_one(data_root):
    """Start next to where the target is at tau_f, facing away: the oracle's first goal is that
    receptacle, and turning to it finds the target."""
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    runner = EpisodeRunner(record)
    tau, tau_f, target = 10, 12, 0  # two hours: the oracle is near-certain
    stand = runner.view(record.boxes[tau_f, target, :3])
    away = float(stand[2] + np.pi)
    spec = EpisodeSpec(0, 1, 1_000_000, target, tau, tau_f, (float(stand[0]), float(stand[1]), away))
    result = runner.run(spec, OraclePosterior(), np.random.default_rng(0))
    runner.close()
    assert result.found_depth == 1 and result.failure is None
    assert 0 < result.steps < 1000 and result.shortest_path < 1.5


def test_a_predicted_goal_outside_the_house_goes_to_the_nearest_reachable_pose(data_root):
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    runner = EpisodeRunner(record)
    pose = runner.view(np.array([-20.0, 3.0, 0.8]))
    runner.close()
    assert runner.grid.is_free(pose[:2]) and runner.grid.component_of(pose[:2]) == runner.grid.main_component
