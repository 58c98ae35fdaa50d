"""`NetworkConfig.query_box` and `NetworkConfig.query_token`: the queried object's box at tau, or its context
token from the map encoder, in the conditioning, from training to sampling."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from flowmaps import inference
from flowmaps.configs import CONFIGS, FlowMapsConfig
from flowmaps.flow import evaluation_times, ode_solve
from flowmaps.network import FlowMapsNetwork
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import RECEPTACLE, SceneTokens, object_token_indices
from flowmaps.train import flow_matching_loss, train_flow
from flowmaps.vae import VAE, LatentStatistics
from tests.flowmaps.test_network import velocity_inputs

REPO = Path(__file__).resolve().parents[2]
# each option: the network's module that reads the queried object, and the plan's argument that carries it
OPTIONS = {
    "query_box": ("query_box_embedding", "query_box"),
    "query_token": ("query_token_projection", "query_token"),
}


def query_inputs(option: str, scenes, picks) -> dict:
    """The velocity's (and the plan's) keyword for `option`: each scene's object `picks` (an index among its
    objects, or one per scene), as its normalised box or its token index (after the scene's receptacles)."""
    tokens = ((scenes.type_flags == RECEPTACLE) & ~scenes.padding_mask).sum(1) + torch.as_tensor(picks)
    if option == "query_box":
        return {"query_box": scenes.boxes[torch.arange(scenes.batch_size), tokens]}
    return {"query_token": tokens}


@pytest.mark.parametrize("option", OPTIONS)
def test_the_velocity_reads_the_queried_object_and_refuses_to_run_without_it(
    option, scenes, tiny_config, network_with_random_gates
):
    network = network_with_random_gates(tiny_config(**{option: True}))
    z, t, tau_f, query = velocity_inputs(4, 3, seed=1)
    context = network.encode_scene(scenes)
    with torch.no_grad():
        here = network.velocity(z, t, tau_f, query, context, **query_inputs(option, scenes, 0))
        there = network.velocity(z, t, tau_f, query, context, **query_inputs(option, scenes, 1))
        again = network.velocity(z, t, tau_f, query, context, **query_inputs(option, scenes, 0))
    assert not torch.allclose(here, there)  # another object of the same scenes changes the field
    assert torch.equal(here, again)
    with pytest.raises(ValueError, match=option):
        network.velocity(z, t, tau_f, query, context)
    plain = network_with_random_gates(tiny_config())
    assert getattr(plain, OPTIONS[option][0]) is None  # the default network has no such input (the paper's)


@pytest.mark.parametrize("query_token", [True, False], ids=["query_token", "class_only"])
def test_objects_of_one_class_in_one_scene_get_their_own_conditioning_only_with_query_token(
    query_token, scenes, tiny_config, network_with_random_gates
):
    """Two queries of the same scene, class, tau_f and t that name different objects: with query_token
    their conditioning c (and so their velocity) differ; conditioned on the class alone they are the same."""
    network = network_with_random_gates(tiny_config(query_token=query_token))
    scene = scenes.index(torch.tensor([3]))  # 6 receptacles, 5 objects
    tokens = object_token_indices(scene, torch.tensor([0, 3]))
    assert tokens.tolist() == [6, 9]
    z, t, tau_f, query = velocity_inputs(1, 2, seed=3)
    z, t, tau_f, query = z.expand(2, -1, -1), t.expand(2), tau_f.expand(2), query.expand(2)
    with torch.no_grad():
        context = network.encode_scene(scene)  # one scene for both rows, shared as in training
        c = network.conditioning(t, tau_f, query, context.tau.expand(2), object_token=context.gather(tokens, 2))
        v = network.velocity(z, t, tau_f, query, context, rows_per_scene=2, query_token=tokens)
    assert torch.equal(c[0], c[1]) is not query_token
    assert torch.allclose(v[0], v[1]) is not query_token
    with pytest.raises(ValueError, match=r"object indices must lie in \[0, 5\)"):
        object_token_indices(scene, torch.tensor([5]))


@pytest.mark.parametrize("option", OPTIONS)
def test_the_plan_with_the_queried_objects_equals_the_step_by_step_velocity(
    option, scenes, tiny_config, network_with_random_gates
):
    network = network_with_random_gates(tiny_config(**{option: True}))
    rows = torch.tensor([0, 0, 0])
    z, _, tau_f, query = velocity_inputs(3, 4, seed=2)
    given = query_inputs(option, scenes.index(rows), torch.tensor([0, 1, 0]))  # two objects of one scene
    with torch.no_grad():
        context = network.encode_scene(scenes).index(rows)
        times = evaluation_times("euler", 20)
        plan = inference.plan(network, times, tau_f, query, context, **given)
        planned = ode_solve(plan, z)
        stepwise = ode_solve(lambda x, t: network.velocity(x, t.expand(3), tau_f, query, context, **given), z)
    torch.testing.assert_close(planned, stepwise, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("option", OPTIONS)
def test_training_and_sampling_carry_the_queried_object(option, tmp_path, tiny_config, synthetic_batches, random_scene):
    torch.manual_seed(0)
    config = tiny_config(**{option: True})
    module, argument = OPTIONS[option]
    vae = VAE(config.vae, config.latent_dim)
    statistics = LatentStatistics(torch.zeros(config.latent_dim), torch.ones(config.latent_dim))
    batch = next(synthetic_batches(seed=4))
    assert batch.query_boxes.shape == (batch.size, 6) and batch.query_tokens.shape == (batch.size,)
    network = FlowMapsNetwork(config.network, config.latent_dim)
    loss = flow_matching_loss(network, vae, statistics, batch, torch.Generator().manual_seed(0), config.coupling)
    loss.backward()
    assert all(p.grad is not None for p in getattr(network, module).parameters())  # the loss reaches it
    ema = train_flow(
        network, vae, statistics, config, synthetic_batches(seed=5), tmp_path, torch.Generator(), progress=False
    )
    logged = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in logged] == [5, 10, 15, 20] and all(math.isfinite(r["loss"]) for r in logged)
    predictor = FlowMapsPredictor(ema, vae, statistics)
    scene = random_scene(np.random.default_rng(0))
    classes, tau_f = torch.tensor([3, 5]), torch.tensor([300, 400])
    objects = torch.tensor([0, 2])
    planned = {}
    plan = inference.plan

    def recording_plan(*args, **kwargs):
        planned.update(kwargs)
        return plan(*args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(inference, "plan", recording_plan)
        boxes = predictor.sample_boxes(scene, classes, tau_f, 5, torch.Generator().manual_seed(1), objects)
    assert boxes.shape == (2, 5, 6) and bool(torch.isfinite(boxes).all())
    # the queried objects' boxes at tau (normalised) or token indices, read from the scene's tokens of them
    expected = query_inputs(option, SceneTokens.cat([scene, scene]), objects)[argument]
    assert torch.equal(planned[argument], expected)
    with pytest.raises(ValueError, match="pass query_objects"):
        predictor.sample_boxes(scene, classes, tau_f, 5, torch.Generator().manual_seed(1))


@pytest.mark.parametrize("option", OPTIONS)
def test_checkpoints_without_the_field_load_with_it_off(option):
    stored = CONFIGS["cpu_without_box"]().to_dict()
    del stored["network"][option]
    assert FlowMapsConfig.from_dict(stored) == CONFIGS["cpu_without_box"]()
    assert not getattr(CONFIGS["paper"]().network, option)


def test_cpu_is_the_recipe_without_the_box_with_it_and_the_token_trial_the_same_with_the_token():
    base = CONFIGS["cpu_without_box"]()
    assert not base.network.query_box and not base.network.query_token
    for name, option in (("cpu", "query_box"), ("cpu_query_token", "query_token")):
        trial = CONFIGS[name]()
        assert getattr(trial.network, option)
        switched_off = dataclasses.replace(trial.network, **{option: False})
        assert dataclasses.replace(trial, name=base.name, network=switched_off) == base


def test_a_checkpoint_saved_without_the_fields_loads_and_samples_without_the_queried_object(random_scene):
    """The shipped habit 3 model predates both fields: it loads strictly (no tensor missing or left over)
    and its samples do not depend on the boxes or indices a caller passes."""
    directory = REPO / "checkpoints" / "habit3" / "cpu"
    network_fields = json.loads((directory / "checkpoint.json").read_text())["config"]["network"]
    assert not set(OPTIONS) & set(network_fields)
    predictor = FlowMapsPredictor.from_checkpoint(directory)
    assert all(getattr(predictor.network, module) is None for module, _ in OPTIONS.values())
    scene = random_scene(np.random.default_rng(1))
    classes, tau_f = torch.tensor([3, 5]), torch.tensor([300, 400])
    plain = predictor.sample_boxes(scene, classes, tau_f, 6, torch.Generator().manual_seed(2))
    assert torch.equal(
        plain, predictor.sample_boxes(scene, classes, tau_f, 6, torch.Generator().manual_seed(2), torch.tensor([1, 3]))
    )
