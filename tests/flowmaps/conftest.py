"""Shared fixtures: one thread, a tiny configuration and synthetic scenes (the real data set comes later)."""

import numpy as np
import pytest
import torch

from flowmaps.configs import FlowMapsConfig
from flowmaps.tokens import SceneTokens
from flowmaps_fixtures import random_scene, tiny_config

torch.set_num_threads(1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def config() -> FlowMapsConfig:
    return tiny_config()


@pytest.fixture
def scenes(rng) -> SceneTokens:
    """Four scenes with different numbers of tokens, so padding is exercised."""
    return SceneTokens.cat([random_scene(rng, n_receptacles=3 + i, n_objects=2 + i) for i in range(4)])
