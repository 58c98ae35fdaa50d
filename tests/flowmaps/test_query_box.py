"""`NetworkConfig.query_box`: the queried object's box at tau in the conditioning, from training to sampling."""

import numpy as np
import pytest
import torch

from flowmaps import inference
from flowmaps.configs import CONFIGS, FlowMapsConfig
from flowmaps.flow import evaluation_times, ode_solve
from flowmaps.predict import FlowMapsPredictor
from flowmaps.train import flow_matching_loss, train_flow
from flowmaps.vae import VAE, LatentStatistics
from tests.flowmaps.test_network import velocity_inputs


def test_the_velocity_reads_the_query_box_and_refuses_to_run_without_it(scenes, tiny_config, network_with_random_gates):
    network = network_with_random_gates(tiny_config(query_box=True))
    z, t, tau_f, query = velocity_inputs(4, 3, seed=1)
    context = network.encode_scene(scenes)
    box = scenes.boxes[:, 0]
    with torch.no_grad():
        here = network.velocity(z, t, tau_f, query, context, query_box=box)
        there = network.velocity(z, t, tau_f, query, context, query_box=box.flip(0))
    assert not torch.allclose(here, there)  # the box changes the field
    assert torch.equal(here[0], network.velocity(z, t, tau_f, query, context, query_box=box)[0])
    with pytest.raises(ValueError, match="query_box"):
        network.velocity(z, t, tau_f, query, context)
    plain = network_with_random_gates(tiny_config())
    assert plain.query_box_embedding is None  # the default network has no such input (the paper's)


def test_the_plan_with_query_boxes_equals_the_step_by_step_velocity(scenes, tiny_config, network_with_random_gates):
    network = network_with_random_gates(tiny_config(query_box=True))
    rows = torch.tensor([0, 0, 0])
    z, _, tau_f, query = velocity_inputs(3, 4, seed=2)
    box = scenes.boxes[0, :3]  # three different boxes of one scene
    with torch.no_grad():
        context = network.encode_scene(scenes).index(rows)
        times = evaluation_times("euler", 20)
        plan = inference.plan(network, times, tau_f, query, context, query_box=box)
        planned = ode_solve(plan, z)
        stepwise = ode_solve(lambda x, t: network.velocity(x, t.expand(3), tau_f, query, context, query_box=box), z)
    torch.testing.assert_close(planned, stepwise, atol=1e-5, rtol=1e-5)


def test_training_and_sampling_carry_the_query_box(tmp_path, tiny_config, synthetic_batches, random_scene):
    torch.manual_seed(0)
    config = tiny_config(query_box=True)
    vae = VAE(config.vae, config.latent_dim)
    statistics = LatentStatistics(torch.zeros(config.latent_dim), torch.ones(config.latent_dim))
    batch = next(synthetic_batches(seed=4))
    assert batch.query_boxes is not None and batch.query_boxes.shape == (batch.size, 6)
    from flowmaps.network import FlowMapsNetwork

    network = FlowMapsNetwork(config.network, config.latent_dim)
    loss = flow_matching_loss(network, vae, statistics, batch, torch.Generator().manual_seed(0), config.coupling)
    loss.backward()
    assert network.query_box_embedding.output_norm.weight.grad is not None  # the loss reaches the embedding
    ema = train_flow(
        network, vae, statistics, config, synthetic_batches(seed=5), tmp_path, torch.Generator(), progress=False
    )
    predictor = FlowMapsPredictor(ema, vae, statistics)
    scene = random_scene(np.random.default_rng(0))
    classes, tau_f = torch.tensor([3, 5]), torch.tensor([300, 400])
    current = torch.tensor([[2.0, 3.0, 0.8, 0.1, 0.1, 0.2], [5.0, 1.0, 0.4, 0.2, 0.2, 0.1]], dtype=torch.float64)
    boxes = predictor.sample_boxes(scene, classes, tau_f, 5, torch.Generator().manual_seed(1), query_boxes=current)
    assert boxes.shape == (2, 5, 6) and bool(torch.isfinite(boxes).all())
    with pytest.raises(ValueError, match="query_boxes"):
        predictor.sample_boxes(scene, classes, tau_f, 5, torch.Generator().manual_seed(1))


def test_checkpoints_without_the_field_load_as_the_paper_network():
    stored = CONFIGS["cpu"]().to_dict()
    del stored["network"]["query_box"]
    assert FlowMapsConfig.from_dict(stored) == CONFIGS["cpu"]()
    assert CONFIGS["cpu_query_box"]().network.query_box and not CONFIGS["paper"]().network.query_box
