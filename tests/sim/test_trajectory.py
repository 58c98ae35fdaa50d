"""Trajectories: determinism, compatible places only, a shorter run a prefix of a longer one."""

from __future__ import annotations

from sim import habits
from sim.trajectory import sample_assignments, simulate

import numpy as np
import pytest

from tests.sim.test_habits import home_a, home_b


def test_same_generator_seed_gives_the_same_trajectory():
    home = home_a()
    a = simulate(home, 2, np.random.default_rng(5))
    b = simulate(home, 2, np.random.default_rng(5))
    c = simulate(home, 2, np.random.default_rng(6))
    assert a.assignment.shape == (habits.T, len(home.objects)) and a.boxes.shape == (habits.T, len(home.objects), 6)
    np.testing.assert_array_equal(a.assignment, b.assignment)
    np.testing.assert_array_equal(a.boxes, b.boxes)
    np.testing.assert_array_equal(a.activity, b.activity)
    assert not np.array_equal(a.assignment, c.assignment)
    np.testing.assert_array_equal(a.receptacle_boxes, home.receptacle_boxes())


def test_every_place_visited_is_a_compatible_receptacle():
    home = home_b()
    for habit in habits.HABITS:
        assignment, _ = sample_assignments(home, habit, np.random.default_rng(habit), n_rollouts=4)
        for i, obj in enumerate(home.objects):
            assert set(np.unique(assignment[..., i])) <= set(home.compatible_receptacles(obj.cls))


@pytest.mark.parametrize("rollouts", [1, 3])
def test_a_shorter_run_is_a_prefix_of_a_longer_one(rollouts):
    """Hours are drawn in blocks; where a block ends must not change what is drawn."""
    home = home_a()
    full, full_z = sample_assignments(home, 3, np.random.default_rng(9), rollouts)
    for hours in (1, 2, 17, 600):
        part, part_z = sample_assignments(home, 3, np.random.default_rng(9), rollouts, hours)
        np.testing.assert_array_equal(part, full[:, :hours])
        np.testing.assert_array_equal(part_z, full_z[:, :hours])
