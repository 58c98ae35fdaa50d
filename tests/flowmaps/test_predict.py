from pathlib import Path

import numpy as np
import pytest
import torch

from flowmaps import inference
from flowmaps.flow import SOLVERS, ode_solve
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import CENTRE_MAX, CENTRE_MIN, denormalise_boxes, object_token_indices
from flowmaps.vae import VAE, LatentStatistics

REPO = Path(__file__).resolve().parents[2]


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
            z1 = ode_solve(
                lambda z, t: network.velocity(z, t.expand(1), torch.tensor([tau_f]), torch.tensor([query]), context),
                noise[index : index + 1],
            )
            single = denormalise_boxes(predictor.vae.decode(predictor.statistics.destandardise(z1))[0])
            torch.testing.assert_close(batched[index], single[0], atol=1e-5, rtol=1e-5)


def test_sample_boxes_wants_one_scene(predictor, scenes):
    with pytest.raises(ValueError, match=r"one scene \(B = 1\); got B = 4"):
        predictor.sample_boxes(scenes, torch.tensor([1]), torch.tensor([1]), 2, torch.Generator())


def test_euler_at_20_evaluations_gives_the_samples_of_20_steps_of_0_05_bit_for_bit(random_scene):
    """The shipped habit-1 model (conditioned on the queried objects' boxes): the default sampler (euler,
    nfe 20) equals, bit for bit, 20 explicit Euler steps z <- z + 0.05 v(z, 0.05 k) through the same plan
    and frozen graphs, written out here."""
    predictor = FlowMapsPredictor.from_checkpoint(REPO / "checkpoints" / "habit1" / "cpu")
    assert (predictor.solver, predictor.nfe) == ("euler", 20) and predictor.network.config.query_box
    scene, queries, tau_f, objects = (
        random_scene(np.random.default_rng(5)),
        torch.tensor([4, 11, 30]),
        torch.tensor([3, 90, 400]),
        torch.tensor([0, 2, 3]),
    )
    samples = predictor.sample_boxes(scene, queries, tau_f, 25, torch.Generator().manual_seed(7), objects)
    network, steps = predictor.network, torch.tensor([k * 0.05 for k in range(20)])
    with torch.inference_mode():
        context = inference.encode_scene(network, scene, frozen=True).index(torch.zeros(3, dtype=torch.long))
        z = torch.randn((3, 25, network.latent_dim), generator=torch.Generator().manual_seed(7))
        boxes_at_tau = scene.boxes[0, object_token_indices(scene, objects)]
        plan = inference.plan(network, steps, tau_f, queries, context, frozen=True, query_box=boxes_at_tau)
        for t in steps:
            z = z + 0.05 * plan(z, t)
        boxes = denormalise_boxes(predictor.vae.decode(predictor.statistics.destandardise(z))[0])
    assert torch.equal(samples, boxes)
    midpoint = FlowMapsPredictor(predictor.network, predictor.vae, predictor.statistics, "midpoint", 20)
    other = midpoint.sample_boxes(scene, queries, tau_f, 25, torch.Generator().manual_seed(7), objects)
    assert not torch.equal(other, samples)
    assert float((other[..., :3] - samples[..., :3]).norm(dim=-1).median()) < 0.1  # the same noise, near


def test_a_predictor_refuses_an_nfe_its_solver_cannot_use(predictor):
    with pytest.raises(ValueError, match=r"rk4 evaluates the velocity 4 times a step.*got 6"):
        FlowMapsPredictor(predictor.network, predictor.vae, predictor.statistics, "rk4", 6)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_solver_samples_through_the_plan_as_through_the_network(predictor, scenes, solver):
    """The plan holds every time the solver asks for (its midpoints and t = 1 included): its samples equal
    the solver's on the network's own velocity, from the same noise."""
    sampler = FlowMapsPredictor(predictor.network, predictor.vae, predictor.statistics, solver, 8)
    scene, queries, tau_f = scenes.index(torch.tensor([1])), torch.tensor([3, 9]), torch.tensor([10, 300])
    sampled = sampler.sample_boxes(scene, queries, tau_f, 5, torch.Generator().manual_seed(4))
    noise = torch.randn((2, 5, 4), generator=torch.Generator().manual_seed(4))
    network = predictor.network
    with torch.no_grad():
        context = network.encode_scene(scene).index(torch.zeros(2, dtype=torch.long))
        z1 = ode_solve(lambda z, t: network.velocity(z, t.expand(2), tau_f, queries, context), noise, solver, 8)
        expected = denormalise_boxes(predictor.vae.decode(predictor.statistics.destandardise(z1))[0])
    torch.testing.assert_close(sampled, expected, atol=1e-5, rtol=1e-5)
