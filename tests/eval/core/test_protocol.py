"""The protocol: ranked goals from samples, the distributional pairs."""

import numpy as np
import pytest

from eval.core.protocol import MAX_PAIRS, query_pairs, rank_goals


def boxes_at(points):
    points = np.asarray(points, dtype=float)
    return np.concatenate([points, np.full((len(points), 3), 0.1)], axis=1)


def test_goals_rank_clusters_by_mass_with_noise_last():
    rng = np.random.default_rng(0)
    big = np.array([5.0, 5.0, 0.8]) + rng.normal(0, 0.1, (15, 3))
    small = np.array([1.0, 1.0, 0.4]) + rng.normal(0, 0.1, (8, 3))
    noise = np.array([[9.0, 1.0, 0.5], [1.0, 9.0, 0.5]])
    goals = rank_goals(boxes_at(np.concatenate([small, noise, big])), agent_xy=np.array([0.0, 0.0]))
    assert [round(goal.mass * 25) for goal in goals] == [15, 8, 1, 1]
    np.testing.assert_allclose(goals[0].point, big.mean(axis=0))
    np.testing.assert_allclose(goals[1].point, small.mean(axis=0))
    assert sum(goal.mass for goal in goals) == pytest.approx(1.0)


def test_equal_masses_are_ranked_by_distance_to_the_agent():
    near, far = [[2.0, 0.0, 0.5]] * 3, [[8.0, 0.0, 0.5]] * 3
    goals = rank_goals(boxes_at(far + near), agent_xy=np.array([0.0, 0.0]))
    assert [goal.point[0] for goal in goals] == [2.0, 8.0]
    goals = rank_goals(boxes_at(far + near), agent_xy=np.array([9.0, 0.0]))
    assert [goal.point[0] for goal in goals] == [8.0, 2.0]


def test_clusters_are_formed_on_the_floor_plane_only():
    stacked = [[3.0, 3.0, 0.2], [3.0, 3.0, 2.0], [3.2, 3.0, 1.0]]  # 1.8 m apart in z, same floor spot
    goals = rank_goals(boxes_at(stacked), agent_xy=np.zeros(2))
    assert len(goals) == 1 and goals[0].mass == 1.0


def test_query_pairs_are_ordered_and_bounded():
    pairs = query_pairs(672)
    assert len(pairs) == MAX_PAIRS == len(set(pairs))
    assert all(0 <= tau < tau_f < 672 for tau, tau_f in pairs)
    assert pairs[0][0] == 0
