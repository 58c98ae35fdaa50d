"""The FlowMaps method: its samples, its checkpoints."""

from pathlib import Path

from sim import catalog
from sim.placement import rest_on_nearest_surface

import numpy as np
import pytest
import torch

from eval.methods.flowmaps_method import FlowMaps, find_checkpoint
from flowmaps.checkpoints import save_checkpoint
from flowmaps.configs import CONFIGS
from flowmaps.network import FlowMapsNetwork
from flowmaps.vae import VAE, LatentStatistics

REPO = Path(__file__).resolve().parents[3]


def test_flowmaps_samples_rest_on_surfaces_when_its_configuration_says_so(minival_query, on_a_surface):
    """The shipped `cpu` model sets rest_on_surfaces: its samples are its decoded centres, each moved
    to the nearest top the object fits on; with the switch off they are the decoded centres."""
    record, query = minival_query
    method = FlowMaps(find_checkpoint(REPO / "checkpoints", 1, "cpu"))
    assert method.rest_on_surfaces
    rested = method.sample(query, 40, np.random.default_rng(0))
    method.rest_on_surfaces = False
    decoded = method.sample(query, 40, np.random.default_rng(0))
    assert all(on_a_surface(record.home, point, query.target_size) for point in rested)
    assert not all(on_a_surface(record.home, point, query.target_size) for point in decoded)
    surfaces = [r.surface for r in record.home.receptacles]
    np.testing.assert_allclose(rested, rest_on_nearest_surface(decoded, query.target_size, surfaces))


def test_flowmaps_checkpoint_of_a_named_configuration(tmp_path):
    """`--flowmaps-config` picks <root>/habit<h>/<config>: shipped first, then a training run."""
    shipped, run = tmp_path / "a" / "habit1" / "paper", tmp_path / "b" / "habit1" / "paper" / "flow" / "last"
    run.mkdir(parents=True)
    (run / "checkpoint.json").write_text("{}")
    assert find_checkpoint([tmp_path / "a", tmp_path / "b"], 1, "paper") == run
    shipped.mkdir(parents=True)
    (shipped / "checkpoint.json").write_text("{}")
    assert find_checkpoint([tmp_path / "a", tmp_path / "b"], 1, "paper") == shipped
    with pytest.raises(FileNotFoundError, match="--config paper"):
        find_checkpoint([tmp_path / "a"], 2, "paper")


def test_the_flowmaps_options_pick_the_solver_and_refuse_an_nfe_it_cannot_use(data_root, minival_query):
    """`{"flowmaps": {"solver": ..., "nfe": ...}}` reaches the sampler: the same noise, other samples."""
    from eval.methods import build_method, method_options

    _, query = minival_query
    build = lambda **sampling: build_method("flowmaps", 1, data_root, REPO / "checkpoints", method_options(**sampling))
    default, midpoint = build(), build(flowmaps_solver="midpoint", flowmaps_nfe=10)
    assert (default.predictor.solver, default.predictor.nfe) == ("euler", 20)
    assert (midpoint.predictor.solver, midpoint.predictor.nfe) == ("midpoint", 10)
    ours, theirs = (m.sample(query, 20, np.random.default_rng(3)) for m in (default, midpoint))
    assert not np.array_equal(ours, theirs) and np.median(np.linalg.norm(ours - theirs, axis=1)) < 0.2
    with pytest.raises(ValueError, match="rk4 evaluates the velocity 4 times a step"):
        build(flowmaps_solver="rk4", flowmaps_nfe=6)


def test_flowmaps_answers_with_a_model_conditioned_on_the_queried_objects_token(tmp_path, minival_query):
    """A `cpu_query_token` checkpoint (fresh weights, the zero-initialised ones randomised so that every
    input counts) answers a query, conditioned on the token of the query's own object (`Query.target`)."""
    config = CONFIGS["cpu_query_token"]()
    torch.manual_seed(0)
    network = FlowMapsNetwork(config.network, config.latent_dim).eval()
    with torch.no_grad():
        for parameter in network.parameters():
            if bool((parameter == 0).all()):
                parameter.normal_(0, 0.3)
    vae = VAE(config.vae, config.latent_dim).eval()
    statistics = LatentStatistics(torch.zeros(config.latent_dim), torch.ones(config.latent_dim))
    save_checkpoint(tmp_path, config, {"network": network, "ema": network, "vae": vae}, 1, statistics)
    _, query = minival_query
    method = FlowMaps(tmp_path)
    rested = method.sample(query, 6, np.random.default_rng(0))
    assert rested.shape == (6, 3) and np.isfinite(rested).all()
    method.rest_on_surfaces = False
    decoded = method.sample(query, 6, np.random.default_rng(0))
    seed = int(np.random.default_rng(0).integers(2**62))  # the method's draw of its generator

    def sampled(target: int) -> np.ndarray:
        classes, tau_f = torch.tensor([catalog.OBJECT_ID[query.target_class]]), torch.tensor([query.tau_f])
        boxes = method.predictor.sample_boxes(
            method.scene(query),
            classes,
            tau_f,
            6,
            torch.Generator().manual_seed(seed),
            query_objects=torch.tensor([target]),
        )
        return boxes[0, :, :3].double().numpy()

    np.testing.assert_array_equal(decoded, sampled(query.target))
    assert not np.allclose(decoded, sampled(query.target + 1))  # another object of the scene, another answer
