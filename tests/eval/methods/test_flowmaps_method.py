"""The FlowMaps method: its samples, its checkpoints."""

from pathlib import Path

from sim.placement import rest_on_nearest_surface

import numpy as np
import pytest

from eval.methods.flowmaps_method import FlowMaps, find_checkpoint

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
