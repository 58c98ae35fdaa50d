"""Checkpoints: save and load round trips, errors that name what is wrong, and every checkpoint shipped
under checkpoints/ matching the code's configuration of its name and sampling."""

import dataclasses
from pathlib import Path

from sim import catalog
from sim.homes import generate_home

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from flowmaps.checkpoints import MODEL_FILE, CheckpointError, load_checkpoint, read_checkpoint_config, save_checkpoint
from flowmaps.configs import CONFIGS, SHIPPED_RECIPES, recipe_of
from flowmaps.network import FlowMapsNetwork
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import scene_from_arrays
from flowmaps.vae import VAE, LatentStatistics


@pytest.fixture
def saved(tmp_path, config, network_with_random_gates):
    """A flow checkpoint with randomised (so non-trivial) weights."""
    network = network_with_random_gates(config)
    vae = VAE(config.vae, config.latent_dim).eval()
    statistics = LatentStatistics(mean=torch.linspace(-1, 1, 4), std=torch.linspace(0.5, 2, 4))
    save_checkpoint(
        tmp_path, config, {"network": network, "ema": network, "vae": vae}, step=7, latent_statistics=statistics
    )
    return tmp_path, FlowMapsPredictor(network, vae, statistics)


def test_round_trip_gives_identical_samples_for_a_fixed_seed(saved, scenes):
    directory, original = saved
    loaded = FlowMapsPredictor.from_checkpoint(directory)
    scene, queries, tau_f = scenes.index(torch.tensor([0])), torch.tensor([3, 7]), torch.tensor([10, 500])
    expected = original.sample_boxes(scene, queries, tau_f, 6, torch.Generator().manual_seed(5))
    actual = loaded.sample_boxes(scene, queries, tau_f, 6, torch.Generator().manual_seed(5))
    assert torch.equal(actual, expected)
    assert torch.equal(loaded.statistics.std, original.statistics.std)


def test_optimizer_and_generator_state_round_trip(tmp_path, config):
    network = FlowMapsNetwork(config.network, config.latent_dim)
    optimizer = torch.optim.AdamW(network.parameters(), lr=1e-3, betas=(0.95, 0.999))
    for _ in range(2):
        network.latent_lift(torch.randn(3, 4)).square().sum().backward()
        optimizer.step()
    generator = torch.Generator().manual_seed(3)
    torch.randn(5, generator=generator)
    save_checkpoint(tmp_path, config, {"network": network}, step=2, optimizer=optimizer, generator=generator)
    fresh = FlowMapsNetwork(config.network, config.latent_dim)
    fresh_optimizer = torch.optim.AdamW(fresh.parameters(), lr=1.0)
    fresh_generator = torch.Generator().manual_seed(0)
    load_checkpoint(tmp_path, {"network": fresh}, optimizer=fresh_optimizer, generator=fresh_generator)
    assert fresh_optimizer.param_groups[0]["lr"] == 1e-3 and fresh_optimizer.param_groups[0]["betas"] == (0.95, 0.999)
    updated = [(p, q) for p, q in zip(network.parameters(), fresh.parameters()) if p in optimizer.state]
    assert len(updated) == 4  # the latent lift's two linears
    for parameter, fresh_parameter in updated:
        for key in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(optimizer.state[parameter][key], fresh_optimizer.state[fresh_parameter][key])
    assert torch.equal(torch.randn(5, generator=fresh_generator), torch.randn(5, generator=generator))


def test_shape_mismatch_names_the_tensor_and_both_shapes(saved, tiny_config):
    directory, _ = saved
    wider = tiny_config()
    wider = dataclasses.replace(wider, network=dataclasses.replace(wider.network, width=64))
    with pytest.raises(
        CheckpointError,
        match=r"module 'ema'.*shape mismatch.*ema\.latent_lift\.0\.weight: "
        r"checkpoint \(32, 4\), model \(64, 4\)",
    ):
        load_checkpoint(directory, {"ema": FlowMapsNetwork(wider.network, wider.latent_dim)})


def test_missing_tensor_is_named(saved, config):
    directory, _ = saved
    tensors = load_file(directory / MODEL_FILE)
    del tensors["vae.box_head.weight"]
    save_file(tensors, directory / MODEL_FILE)
    with pytest.raises(CheckpointError, match=r"module 'vae'.*missing tensors \['vae\.box_head\.weight'\]"):
        load_checkpoint(directory, {"vae": VAE(config.vae, config.latent_dim)})


def test_missing_module_lists_what_the_checkpoint_holds(saved, config):
    directory, _ = saved
    expected = r"no weights for modules \['critic'\]; it holds \['ema', 'network', 'vae'\]"
    with pytest.raises(CheckpointError, match=expected):
        load_checkpoint(directory, {"critic": VAE(config.vae, config.latent_dim)})


def test_config_mismatch_names_the_fields(saved, config):
    directory, _ = saved
    other = dataclasses.replace(config, latent_dim=8)
    with pytest.raises(CheckpointError, match=r"config does not match: latent_dim: checkpoint 4, expected 8"):
        load_checkpoint(directory, {}, expected_config=other)


def test_corrupt_or_absent_files_give_clear_errors(saved, tmp_path_factory):
    directory, _ = saved
    (directory / MODEL_FILE).write_bytes(b"not a safetensors file at all")
    with pytest.raises(CheckpointError, match="corrupt safetensors file"):
        load_checkpoint(directory, {})
    (directory / "checkpoint.json").write_text("{ truncated")
    with pytest.raises(CheckpointError, match="corrupt JSON"):
        load_checkpoint(directory, {})
    empty = tmp_path_factory.mktemp("empty")
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        load_checkpoint(empty, {})


# --- the shipped checkpoints ----------------------------------------------------------------

SHIPPED = sorted(
    p
    for p in (Path(__file__).resolve().parents[2] / "checkpoints").glob("habit*/*/checkpoint.json")
    if p.parent.name in CONFIGS
)  # FlowMaps configurations (habit<h>/homer etc. are other models)


def test_checkpoints_are_shipped():
    assert SHIPPED, "no checkpoint under checkpoints/ (python -m flowmaps.export --habit N writes one)"


@pytest.mark.parametrize("metadata", SHIPPED, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_shipped_checkpoint_matches_its_config_and_samples(metadata):
    directory = metadata.parent
    config = read_checkpoint_config(directory)
    assert config.name == directory.name
    assert recipe_of(config) in (directory.name, *SHIPPED_RECIPES.get(directory.name, ())), (
        f"{directory}: retrain or re-export; the {directory.name} config changed"
    )
    assert (directory.parent / "freq_prior.json").is_file()
    assert sum(f.stat().st_size for f in directory.iterdir()) <= 10_000_000
    predictor = FlowMapsPredictor.from_checkpoint(directory)
    home = generate_home(1_000_000)
    boxes = np.array(
        [[r.box[0], r.box[1], r.surface[4] + o.size[2] / 2, *o.size] for r, o in zip(home.receptacles, home.objects)]
    )
    scene = scene_from_arrays(
        home.receptacle_boxes(),
        [catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles],
        boxes,
        [catalog.OBJECT_ID[o.cls] for o in home.objects[: len(boxes)]],
        10,
    )
    classes = torch.tensor([catalog.OBJECT_ID[o.cls] for o in home.objects[: len(boxes)]])
    given = {"query_objects": torch.arange(len(boxes))}
    samples = predictor.sample_boxes(
        scene, classes, torch.full_like(classes, 200), 8, torch.Generator().manual_seed(0), **given
    )
    assert samples.shape == (len(classes), 8, 6) and torch.isfinite(samples).all()
    assert (samples[..., 3:] > 0).all()
