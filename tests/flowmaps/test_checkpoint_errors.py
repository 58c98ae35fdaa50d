"""Checkpoint errors stay one readable line: config fields of the wrong type are named with their file,
and a width mismatch lists a few tensors, not every one."""

import dataclasses
import json

import pytest

from flowmaps.checkpoints import (
    METADATA_FILE,
    CheckpointError,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from flowmaps.network import FlowMapsNetwork


@pytest.fixture
def saved(tmp_path, tiny_config):
    config = tiny_config()
    network = FlowMapsNetwork(config.network, config.latent_dim)
    save_checkpoint(tmp_path, config, {"network": network}, step=3)
    return tmp_path, config


def _edit(directory, section, field, value):
    path = directory / METADATA_FILE
    metadata = json.loads(path.read_text())
    (metadata["config"][section] if section else metadata["config"])[field] = value
    path.write_text(json.dumps(metadata))


@pytest.mark.parametrize(
    ("section", "field", "value", "message"),
    [
        ("network", "width", "abc", "config.network.width must be an integer, got 'abc'"),
        ("network", "width", 32.5, "config.network.width must be an integer, got 32.5"),
        ("network", "heads", True, "config.network.heads must be an integer, got True"),
        ("network", "dropout", "0.1", "config.network.dropout must be a number, got '0.1'"),
        ("network", "no_query_class", 1, "config.network.no_query_class must be true or false, got 1"),
        (None, "latent_dim", None, "config.latent_dim must be an integer, got None"),
        ("flow_training", "betas", [0.9, "x"], "config.flow_training.betas must be a list of 2 numbers"),
        ("flow_training", "betas", [0.9], "config.flow_training.betas must be a list of 2 numbers"),
    ],
)
def test_a_config_field_of_the_wrong_type_is_named_with_its_file(saved, section, field, value, message):
    directory, _ = saved
    _edit(directory, section, field, value)
    for read in (read_checkpoint_config, lambda d: load_checkpoint(d, {})):
        with pytest.raises(CheckpointError) as error:
            read(directory)
        text = str(error.value)
        assert message in text and str(directory / METADATA_FILE) in text and "\n" not in text
        assert isinstance(error.value, ValueError)  # what the commands turn into one line


def test_an_int_for_a_float_field_is_fine(saved):
    directory, config = saved
    _edit(directory, "network", "dropout", 0)
    assert read_checkpoint_config(directory).network.dropout == 0


def test_a_width_mismatch_lists_three_tensors_and_how_many_more(saved, tiny_config):
    directory, config = saved
    wider = dataclasses.replace(config, network=dataclasses.replace(config.network, width=64))
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(directory, {"network": FlowMapsNetwork(wider.network, wider.latent_dim)})
    text = str(error.value)
    n = sum(
        1
        for key, value in FlowMapsNetwork(wider.network, wider.latent_dim).state_dict().items()
        if value.shape != FlowMapsNetwork(config.network, config.latent_dim).state_dict()[key].shape
    )
    assert n > 3
    assert text.count("checkpoint (") == 3 and f"... and {n - 3} more" in text and len(text) < 1000
