"""The search baselines: random order, last seen, scored search (CEG, OSG)."""

import numpy as np
import pytest

from eval.methods.baselines import LastSeen, RandomOrder, ScoredSearch
from eval.methods.priors import FreqPrior


def test_random_samples_lie_on_compatible_surfaces(minival_query, on_a_surface):
    record, query = minival_query
    samples = RandomOrder().sample(query, 40, np.random.default_rng(0))
    assert samples.shape == (40, 3)
    assert all(on_a_surface(record.home, point, query.target_size) for point in samples)


def test_last_seen_starts_where_the_object_was(data_root, minival_query):
    _, query = minival_query
    goals = LastSeen(FreqPrior(data_root, 1)).goals(query, np.zeros(2), np.random.default_rng(0)).goals
    assert np.allclose(goals[0].point, query.object_boxes[query.target, :3])
    assert goals[0].receptacle == query.assignment[query.target]
    assert len({g.receptacle for g in goals}) == len(goals) <= 10


def test_scored_search_rules(data_root, minival_query):
    record, query = minival_query
    prior = FreqPrior(data_root, 1)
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
