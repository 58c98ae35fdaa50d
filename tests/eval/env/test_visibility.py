"""Visibility cases that tests/sim/test_world.py lacks: behind a wall, just outside the field of view.
The cases are built by the visibility benchmark (benchmarks/visibility.py), which reports them all."""

import importlib.util
from pathlib import Path

import pytest

from eval.env.world import World

# benchmarks/ is scripts, not an installed package: load the module from its file.
_spec = importlib.util.spec_from_file_location(
    "visibility_benchmark", Path(__file__).resolve().parents[3] / "benchmarks" / "visibility.py")
_benchmark = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_benchmark)
case_home, constructed_cases = _benchmark.case_home, _benchmark.constructed_cases


@pytest.fixture(scope="module")
def cases():
    home, grid = next(filter(None, map(case_home, range(3, 53))))
    with World(home, (*grid.nearest_free(home.receptacles[0].box[:2]), 0.0)) as world:
        yield constructed_cases(world, grid)


def _case(cases, start):
    return next(case for name, case in cases.items() if name.startswith(start))


def test_object_behind_a_wall_is_not_seen(cases):
    behind = _case(cases, "behind a wall")
    assert behind["distance"] <= 1.25 and behind["pixels"] == 0 and not behind["ray"] and not behind["visible"]
    control = _case(cases, "control: 0.2 m in front of the same wall")
    assert control["visible"]


def test_object_outside_the_field_of_view_is_not_seen(cases):
    beside = _case(cases, "out of the field of view")
    assert beside["distance"] <= 1.25 and beside["pixels"] == 0 and not beside["visible"]
    assert beside["ray"]  # nothing in between: only the field of view hides it
