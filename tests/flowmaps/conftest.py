"""Shared fixtures: one thread, a tiny configuration and synthetic scenes (the real data set comes later).

`tiny_config`, `random_scene` and `network_with_random_gates` are the helper functions themselves, so a
test calls them with the arguments it needs."""

import dataclasses

import numpy as np
import pytest
import torch

from flowmaps.configs import FlowMapsConfig, NetworkConfig, OptimiserConfig, VAEConfig
from flowmaps.data import TrainingBatch
from flowmaps.network import FlowMapsNetwork
from flowmaps.tokens import OBJECT, SceneTokens, scene_from_arrays


def _tiny_config(**network_overrides) -> FlowMapsConfig:
    """A model small enough to train in seconds on one core; keyword arguments override NetworkConfig fields."""
    schedule = OptimiserConfig(
        iterations=20, batch_size=16, lr=1e-3, warmup_steps=5, validation_every=10, checkpoint_every=10, log_every=5
    )
    return FlowMapsConfig(
        name="tiny",
        latent_dim=4,
        network=dataclasses.replace(
            NetworkConfig(width=32, encoder_depth=1, cdit_depth=2, heads=4), **network_overrides
        ),
        vae=VAEConfig(width=32, depth=1, kl_warmup_steps=10),
        vae_training=schedule,
        flow_training=schedule,
    )


def _random_scene(
    rng: np.random.Generator, n_receptacles: int = 6, n_objects: int = 4, tau: int | None = None, max_tokens: int = 12
) -> SceneTokens:
    """A synthetic scene: furniture-sized receptacles and small objects scattered over a 10 m square."""
    receptacles = np.concatenate(
        [
            rng.uniform(0, 10, (n_receptacles, 2)),
            rng.uniform(0.2, 1.0, (n_receptacles, 1)),
            rng.uniform(0.3, 2.0, (n_receptacles, 3)),
        ],
        axis=1,
    )
    objects = np.concatenate(
        [
            rng.uniform(0, 10, (n_objects, 2)),
            rng.uniform(0.4, 1.2, (n_objects, 1)),
            rng.uniform(0.02, 0.4, (n_objects, 3)),
        ],
        axis=1,
    )
    return scene_from_arrays(
        receptacles,
        rng.integers(0, 17, n_receptacles),
        objects,
        rng.integers(0, 41, n_objects),
        int(rng.integers(0, 672)) if tau is None else tau,
        max_tokens=max_tokens,
    )


def _network_with_random_gates(config: FlowMapsConfig) -> FlowMapsNetwork:
    """A network whose zero-initialised parameters are randomised, so every path carries signal."""
    torch.manual_seed(0)
    network = FlowMapsNetwork(config.network, config.latent_dim).eval()
    with torch.no_grad():
        for parameter in network.parameters():
            if bool((parameter == 0).all()):
                parameter.normal_(0, 0.3)
    return network


@pytest.fixture(scope="session")
def tiny_config():
    """tiny_config(**network_overrides) -> FlowMapsConfig: a model that trains in seconds on one core."""
    return _tiny_config


@pytest.fixture(scope="session")
def random_scene():
    """random_scene(rng, n_receptacles=6, n_objects=4, tau=None, max_tokens=12) -> SceneTokens."""
    return _random_scene


@pytest.fixture(scope="session")
def network_with_random_gates():
    """network_with_random_gates(config) -> FlowMapsNetwork with its zero-initialised parameters randomised."""
    return _network_with_random_gates


@pytest.fixture(autouse=True)
def one_thread():
    """Every test starts on one torch thread: an entry point's --threads (default 2) ends with its test, so
    a later test never runs two threads against a busy second core."""
    torch.set_num_threads(1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def config(tiny_config) -> FlowMapsConfig:
    return tiny_config()


@pytest.fixture
def scenes(rng, random_scene) -> SceneTokens:
    """Four scenes with different numbers of tokens, so padding is exercised."""
    return SceneTokens.cat([random_scene(rng, n_receptacles=3 + i, n_objects=2 + i) for i in range(4)])


@pytest.fixture(scope="session")
def synthetic_batches(random_scene):
    """synthetic_batches(seed, batch_size=16, limit=None): an iterator of batches whose target is the queried
    object's own box in the scene (enough to exercise training)."""

    def batches(seed: int, batch_size: int = 16, limit: int | None = None):
        rng = np.random.default_rng(seed)
        produced = 0
        while limit is None or produced < limit:
            scenes = [random_scene(rng, tau=int(rng.integers(0, 600))) for _ in range(batch_size)]
            picks = [int(rng.choice(np.flatnonzero(s.type_flags[0].numpy() == OBJECT))) for s in scenes]
            scene = SceneTokens.cat(scenes)
            rows = torch.arange(batch_size)
            yield TrainingBatch(
                scene=scene,
                query_class=scene.class_ids[rows, picks],
                tau_f=scene.tau + torch.from_numpy(rng.integers(1, 72, batch_size)),
                target_boxes=scene.boxes[rows, picks],
                query_boxes=scene.boxes[rows, picks],
                query_tokens=torch.tensor(picks),
            )
            produced += 1

    return batches
