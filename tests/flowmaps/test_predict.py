import numpy as np
import pytest
import torch

from flowmaps.flow import euler_solve
from flowmaps.predict import FlowMapsPredictor, rank_goals
from flowmaps.tokens import CENTRE_MAX, CENTRE_MIN, denormalise_boxes
from flowmaps.vae import VAE, LatentStatistics

from flowmaps_fixtures import network_with_random_gates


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


@pytest.fixture
def predictor(config):
    network = network_with_random_gates(config)
    vae = VAE(config.vae, config.latent_dim)
    return FlowMapsPredictor(network, vae, LatentStatistics(mean=torch.zeros(4), std=torch.ones(4)))


def test_sampling_is_deterministic_given_the_generator(predictor, scenes):
    scene, queries, tau_f = scenes.index(torch.tensor([2])), torch.tensor([1, 2, 3]), torch.tensor([5, 50, 500])
    first = predictor.sample_boxes(scene, queries, tau_f, 25, torch.Generator().manual_seed(0))
    again = predictor.sample_boxes(scene, queries, tau_f, 25, torch.Generator().manual_seed(0))
    other = predictor.sample_boxes(scene, queries, tau_f, 25, torch.Generator().manual_seed(1))
    assert first.shape == (3, 25, 6)
    assert torch.equal(first, again) and not torch.equal(first, other)
    assert bool((first[..., :3] >= CENTRE_MIN).all() and (first[..., :3] <= CENTRE_MAX).all())
    assert bool((first[..., 3:] > 0).all())


def test_batched_queries_equal_one_query_at_a_time(predictor, scenes):
    """Each query's samples depend only on its own noise, not on the other queries in the batch."""
    scene = scenes.index(torch.tensor([0]))
    generator = torch.Generator().manual_seed(4)
    batched = predictor.sample_boxes(scene, torch.tensor([3, 9]), torch.tensor([10, 300]), 5, generator)
    # The batched call drew noise [2, 5, d_z]; replay the same draws query by query.
    noise = torch.randn((2, 5, 4), generator=torch.Generator().manual_seed(4))
    network = predictor.network
    with torch.no_grad():
        context = network.encode_scene(scene)
        for index, (query, tau_f) in enumerate([(3, 10), (9, 300)]):
            z1 = euler_solve(lambda z, t: network.velocity(z, t.expand(1), torch.tensor([tau_f]), torch.tensor([query]),
                                                           context), noise[index:index + 1])
            single = denormalise_boxes(predictor.vae.decode(predictor.statistics.destandardise(z1))[0])
            torch.testing.assert_close(batched[index], single[0], atol=1e-5, rtol=1e-5)


def test_goals_for_one_query_are_reproducible(predictor, scenes):
    scene = scenes.index(torch.tensor([1]))
    goals = predictor.goals(scene, 4, 100, np.zeros(2), torch.Generator().manual_seed(0))
    again = predictor.goals(scene, 4, 100, np.zeros(2), torch.Generator().manual_seed(0))
    assert [g.mass for g in goals] == [g.mass for g in again]
    assert all(np.array_equal(a.point, b.point) for a, b in zip(goals, again))
    assert sum(g.mass for g in goals) == pytest.approx(1.0)


def test_sample_boxes_wants_one_scene(predictor, scenes):
    with pytest.raises(ValueError, match=r"one scene \(B = 1\); got B = 4"):
        predictor.sample_boxes(scenes, torch.tensor([1]), torch.tensor([1]), 2, torch.Generator())
