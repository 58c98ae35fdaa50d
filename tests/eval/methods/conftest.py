"""Fixtures of the methods' tests: a query in a minival home of the tiny data set, the surface test."""

from sim.dataset import home_path, load_home

import pytest

from eval.core.protocol import query_at


@pytest.fixture(scope="session")
def minival_query(data_root):
    """(record, query): home 1000000 of the tiny data set, its object at 100 h asked for at 400 h."""
    record = load_home(home_path(data_root, 1, "val", 1_000_000))
    return record, query_at(record.home, 1, record.assignment, record.boxes, 0, 100, 400)


@pytest.fixture(scope="session")
def on_a_surface():
    """on_a_surface(home, point, size): does an object of `size` centred at `point` rest on a receptacle top?"""

    def rests(home, point, size) -> bool:
        return any(
            r.surface[0] - 1e-6 <= point[0] <= r.surface[2] + 1e-6
            and r.surface[1] - 1e-6 <= point[1] <= r.surface[3] + 1e-6
            and abs(point[2] - size[2] / 2 - r.surface[4]) < 1e-3
            for r in home.receptacles
        )

    return rests
