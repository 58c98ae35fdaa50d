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
