import pytest
import torch

from flowmaps.flow import euler_solve
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import CENTRE_MAX, CENTRE_MIN, denormalise_boxes
from flowmaps.vae import VAE, LatentStatistics


@pytest.fixture
def predictor(config, network_with_random_gates):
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
            z1 = euler_solve(
                lambda z, t: network.velocity(z, t.expand(1), torch.tensor([tau_f]), torch.tensor([query]), context),
                noise[index : index + 1],
            )
            single = denormalise_boxes(predictor.vae.decode(predictor.statistics.destandardise(z1))[0])
            torch.testing.assert_close(batched[index], single[0], atol=1e-5, rtol=1e-5)


def test_sample_boxes_wants_one_scene(predictor, scenes):
    with pytest.raises(ValueError, match=r"one scene \(B = 1\); got B = 4"):
        predictor.sample_boxes(scenes, torch.tensor([1]), torch.tensor([1]), 2, torch.Generator())
