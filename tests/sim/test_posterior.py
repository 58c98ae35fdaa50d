"""The exact posterior: against Monte Carlo, the other objects' evidence, the scene itself at tau_f = tau."""

from __future__ import annotations

from sim import habits
from sim.posterior import activity_posterior, posterior
from sim.trajectory import sample_assignments, simulate

import numpy as np
import pytest

from tests.sim.test_habits import OBJECTS, home_a, home_b


@pytest.mark.parametrize(
    "habit, tau, horizon, objects",
    [
        (1, 2 * 24 + 10, 4, tuple(OBJECTS)),
        (1, 4 * 24 + 17, 16, ("CellPhone", "Laptop")),
        (2, 3 * 24 + 21, 9, ("CellPhone", "Laptop")),
        (2, 24 + 13, 27, tuple(OBJECTS)),
        (3, 5 * 24 + 9, 30, tuple(OBJECTS)),
        (3, 2 * 24 + 3, 8, ("CellPhone", "Laptop")),
    ],
)
def test_posterior_matches_monte_carlo(habit, tau, horizon, objects):
    """Condition 40 000 rollouts on their scene at tau; the query's place at tau_f must match the posterior."""
    home = home_a(objects=objects)
    tau_f = tau + horizon
    assignment, _ = sample_assignments(home, habit, np.random.default_rng(100 + habit), 40_000, tau_f + 1)
    scenes, counts = np.unique(assignment[:, tau], axis=0, return_counts=True)
    checked = 0
    for scene in scenes[np.argsort(-counts)[:3]]:
        match = (assignment[:, tau] == scene).all(axis=1)
        if match.sum() < 500:
            continue
        for query in ("CellPhone", "Laptop"):
            i = [o.cls for o in home.objects].index(query)
            cand, prob = posterior(home, habit, query, scene, tau, tau_f)
            assert prob.sum() == pytest.approx(1.0) and (prob >= 0).all()
            n = match.sum()
            freq = np.array([(assignment[match, tau_f, i] == c).mean() for c in cand])
            tolerance = 4.5 * np.sqrt(prob * (1 - prob) / n) + 2e-3
            assert np.all(np.abs(freq - prob) <= tolerance), (scene, query, freq.round(3), prob.round(3))
        checked += 1
    assert checked >= 2


def test_other_objects_carry_information_about_the_query():
    """At 20:00 a laptop on the desk means work, on the sofa relaxing: that moves the phone's posterior."""
    home = home_a()
    tau = 2 * 24 + 20
    recs = {r.cls: r.index for r in home.receptacles}
    work, relax = habits.ACTIVITIES.index("work"), habits.ACTIVITIES.index("relax")
    posteriors = []
    for laptop in (recs["Desk"], recs["Sofa"]):
        scene = np.array([recs["Desk"], laptop, recs["Desk"], recs["CoffeeTable"]])
        activity = activity_posterior(home, 2, scene, tau)
        assert activity[work if laptop == recs["Desk"] else relax] > 0.5
        posteriors.append(posterior(home, 2, "CellPhone", scene, tau, tau + 3)[1])
    assert 0.5 * np.abs(posteriors[0] - posteriors[1]).sum() > 0.15


def test_posterior_at_the_same_hour_is_the_scene():
    home = home_b()
    traj = simulate(home, 3, np.random.default_rng(1))
    cand, prob = posterior(home, 3, "Laptop", traj.assignment[100], 100, 100)
    assert cand[np.argmax(prob)] == traj.assignment[100, 1] and prob.max() == pytest.approx(1.0)
