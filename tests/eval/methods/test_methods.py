from pathlib import Path

import numpy as np
import pytest

from eval.methods import DISTRIBUTIONAL_METHODS, build_method
from eval.protocol import query_at
from eval.methods.baselines import LastSeen, RandomOrder, ScoredSearch
from eval.methods.priors import EmpiricalMean, FreqPrior, OraclePosterior
from sim.dataset import home_path, load_home
from sim.habits import posterior


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_data):
    root = tiny_data(tmp_path_factory.mktemp("data"))
    record = load_home(home_path(root, 1, "val", 1_000_000))
    query = query_at(record.home, 1, record.assignment, record.boxes, 0, 100, 400)
    return root, record, query


def test_samples_lie_on_compatible_surfaces(setup):
    root, record, query = setup
    home = record.home
    for method in (FreqPrior(root, 1), OraclePosterior(), RandomOrder()):
        samples = method.sample(query, 40, np.random.default_rng(0))
        assert samples.shape == (40, 3)
        for point in samples:
            on = [r for r in home.receptacles
                  if r.surface[0] - 1e-6 <= point[0] <= r.surface[2] + 1e-6 and r.surface[1] - 1e-6 <= point[1] <= r.surface[3] + 1e-6
                  and abs(point[2] - query.target_size[2] / 2 - r.surface[4]) < 1e-3]
            assert on, (method.name, point)


def _on_a_surface(home, point, size) -> bool:
    return any(r.surface[0] - 1e-6 <= point[0] <= r.surface[2] + 1e-6 and r.surface[1] - 1e-6 <= point[1] <= r.surface[3] + 1e-6
               and abs(point[2] - size[2] / 2 - r.surface[4]) < 1e-3 for r in home.receptacles)


def test_flowmaps_samples_rest_on_surfaces_when_its_configuration_says_so(setup):
    """The shipped `cpu` model sets rest_on_surfaces: its samples are its decoded centres, each moved
    to the nearest top the object fits on; with the switch off they are the decoded centres."""
    from eval.methods.flowmaps_method import FlowMaps, find_checkpoint
    from sim.placement import rest_on_nearest_surface

    _, record, query = setup
    method = FlowMaps(find_checkpoint(Path(__file__).resolve().parents[3] / "checkpoints", 1, "cpu"))
    assert method.rest_on_surfaces
    rested = method.sample(query, 40, np.random.default_rng(0))
    method.rest_on_surfaces = False
    decoded = method.sample(query, 40, np.random.default_rng(0))
    assert all(_on_a_surface(record.home, point, query.target_size) for point in rested)
    assert not all(_on_a_surface(record.home, point, query.target_size) for point in decoded)
    surfaces = [r.surface for r in record.home.receptacles]
    np.testing.assert_allclose(rested, rest_on_nearest_surface(decoded, query.target_size, surfaces))


def test_oracle_goals_follow_the_posterior(setup):
    _, record, query = setup
    receptacles, p = posterior(record.home, 1, query.target_class, query.assignment, query.tau, query.tau_f)
    goals = OraclePosterior().goals(query, np.zeros(2), np.random.default_rng(0)).goals
    assert goals[0].receptacle == receptacles[np.argmax(p)]
    assert [g.mass for g in goals] == sorted([g.mass for g in goals], reverse=True)


def test_freqprior_probabilities_and_point_predictors(setup):
    root, _, query = setup
    receptacles, p = FreqPrior(root, 1).receptacle_probabilities(query)
    assert p.sum() == pytest.approx(1.0) and (p >= 0).all()
    point = EmpiricalMean().sample(query, 5, np.random.default_rng(0))
    assert point.shape == (5, 3) and np.allclose(point, point[0])


def test_last_seen_starts_where_the_object_was(setup):
    root, _, query = setup
    goals = LastSeen(FreqPrior(root, 1)).goals(query, np.zeros(2), np.random.default_rng(0)).goals
    assert np.allclose(goals[0].point, query.object_boxes[query.target, :3])
    assert goals[0].receptacle == query.assignment[query.target]
    assert len({g.receptacle for g in goals}) == len(goals) <= 10


def test_scored_search_rules(setup):
    root, record, query = setup
    prior = FreqPrior(root, 1)
    receptacles, p = prior.receptacle_probabilities(query)
    ceg, osg = ScoredSearch(prior, "ceg"), ScoredSearch(prior, "osg")
    # Equal distances: CEG takes the most probable receptacle, and never one already visited.
    assert ceg.next_goal(query, [], lambda point: 2.0).receptacle == receptacles[np.argmax(p)]
    visited = []
    while (goal := ceg.next_goal(query, visited, lambda point: 2.0)) is not None:
        assert goal.receptacle not in visited
        visited.append(goal.receptacle)
    assert len(visited) == min(10, int((p > 0).sum()))
    # One unlikely receptacle right next to the agent: OSG's distance term wins.
    unlikely = int(receptacles[p > 0][np.argmin(p[p > 0])])
    here = record.home.receptacles[unlikely].surface

    def distance(point):
        return 0.25 if here[0] <= point[0] <= here[2] and here[1] <= point[1] <= here[3] else 50.0

    assert osg.next_goal(query, [], distance).receptacle == unlikely
    with pytest.raises(ValueError, match="unknown scored search"):
        ScoredSearch(prior, "bfs")


def test_unknown_method_and_missing_checkpoint(setup, tmp_path):
    root, _, _ = setup
    with pytest.raises(ValueError, match="unknown method 'homer'"):
        build_method("homer", 1, root, tmp_path, choices=DISTRIBUTIONAL_METHODS)
    with pytest.raises(ValueError, match="unknown method 'flowmap'"):
        build_method("flowmap", 1, root, tmp_path)
    with pytest.raises(FileNotFoundError, match="python -m flowmaps.train_vae --habit 1"):
        build_method("flowmaps", 1, root, tmp_path)


def test_flowmaps_checkpoint_of_a_named_configuration(tmp_path):
    """`--flowmaps-config` picks <root>/habit<h>/<config>: shipped first, then a training run."""
    from eval.methods.flowmaps_method import find_checkpoint

    shipped, run = tmp_path / "a" / "habit1" / "paper", tmp_path / "b" / "habit1" / "paper" / "flow" / "last"
    run.mkdir(parents=True)
    (run / "checkpoint.json").write_text("{}")
    assert find_checkpoint([tmp_path / "a", tmp_path / "b"], 1, "paper") == run
    shipped.mkdir(parents=True)
    (shipped / "checkpoint.json").write_text("{}")
    assert find_checkpoint([tmp_path / "a", tmp_path / "b"], 1, "paper") == shipped
    with pytest.raises(FileNotFoundError, match="--config paper"):
        find_checkpoint([tmp_path / "a"], 2, "paper")
