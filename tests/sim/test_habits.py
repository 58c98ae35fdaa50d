"""Habits: the chains, the background closed forms, distinct habits, class-level routines, layout ties."""

from __future__ import annotations

from sim import habits
from sim.habit_stats import habit_statistics
from sim.homes import generate_home
from sim.homespec import DynamicObject, HomeSpec, Receptacle, Room, validate
from sim.posterior import posterior
from sim.trajectory import sample_assignments, simulate

import numpy as np
import pytest

OBJECTS = {
    "CellPhone": (0.08, 0.15, 0.01),
    "Laptop": (0.4, 0.3, 0.29),
    "Book": (0.22, 0.27, 0.03),
    "RemoteControl": (0.06, 0.21, 0.02),
}


def hand_built_home(seed: int, rooms, pieces, objects=tuple(OBJECTS)) -> HomeSpec:
    """A home from (type, rect) rooms, (cls, room, cx, cy, w, d, h) floor pieces and OBJECTS classes."""
    recs = []
    for k, (cls, room, cx, cy, w, d, h) in enumerate(pieces):
        surface = (cx - w / 2 + 0.03, cy - d / 2 + 0.03, cx + w / 2 - 0.03, cy + d / 2 - 0.03, h)
        recs.append(Receptacle(k, cls, room, (cx, cy, h / 2, w, d, h), surface, 90))
    home = HomeSpec(
        seed,
        "hand-built",
        2.0,
        2.7,
        tuple(Room(i, t, (r,)) for i, (t, r) in enumerate(rooms)),
        (),
        (),
        tuple(recs),
        tuple(DynamicObject(c, OBJECTS[c]) for c in objects),
    )
    validate(home)
    return home


def home_a(seed: int = 11, objects=tuple(OBJECTS)) -> HomeSpec:
    """Bedroom on the left, living room on the right; side table 1 stands by the bed."""
    return hand_built_home(
        seed,
        [("Bedroom", (0, 0, 5, 4)), ("LivingRoom", (5, 0, 10, 4))],
        [
            ("Bed", 0, 1.2, 2.0, 1.4, 2.2, 0.55),
            ("SideTable", 0, 2.25, 3.6, 0.5, 0.4, 0.6),
            ("SideTable", 0, 4.5, 0.5, 0.5, 0.4, 0.6),
            ("Desk", 0, 3.8, 3.6, 1.4, 0.6, 0.78),
            ("Dresser", 0, 3.5, 0.4, 1.2, 0.5, 0.95),
            ("Sofa", 1, 7.5, 3.5, 2.2, 0.9, 0.45),
            ("CoffeeTable", 1, 7.5, 2.2, 1.1, 0.6, 0.44),
            ("TVStand", 1, 7.5, 0.4, 1.2, 0.5, 0.7),
        ],
        objects,
    )


def home_b(seed: int = 12) -> HomeSpec:
    """A different layout: living room first, a second desk, an armchair; side table 2 is by the bed."""
    return hand_built_home(
        seed,
        [("LivingRoom", (0, 0, 6, 5)), ("Bedroom", (6, 0, 11, 5))],
        [
            ("Sofa", 0, 3.0, 1.0, 2.4, 0.9, 0.45),
            ("CoffeeTable", 0, 3.0, 2.3, 1.2, 0.7, 0.42),
            ("SideTable", 1, 10.25, 3.95, 0.45, 0.38, 0.62),
            ("Desk", 0, 1.0, 4.6, 1.2, 0.6, 0.76),
            ("TVStand", 0, 3.0, 4.6, 1.2, 0.6, 0.7),
            ("Bed", 1, 9.0, 2.5, 1.6, 2.2, 0.55),
            ("SideTable", 1, 6.5, 0.4, 0.5, 0.4, 0.66),
            ("Desk", 1, 7.0, 4.6, 1.2, 0.6, 0.8),
            ("Dresser", 1, 10.3, 0.5, 1.2, 0.5, 1.0),
            ("ArmChair", 0, 5.0, 2.5, 0.9, 0.9, 0.45),
        ],
    )


def test_transition_matrices_are_stochastic():
    home = home_a()
    for habit in habits.HABITS:
        p = habits.transition_matrices(home, habit, "Book")
        n = len(home.compatible_receptacles("Book"))
        assert p.shape == (habits.T, n, n)
        np.testing.assert_allclose(p.sum(-1), 1.0)
        a = habits.activity_matrices(habit)
        assert a.shape == (habits.T, habits.K, habits.K) and (a >= 0).all()
        np.testing.assert_allclose(a.sum(-1), 1.0)


@pytest.mark.parametrize("habit", sorted(habits.HABITS))
def test_background_closed_forms_equal_the_product_of_transition_matrices(habit):
    """m_t and b (the background propagated from a seen place) against m_0 P_0 ... and e_x P_tau ..."""
    home = home_b()
    model = habits.habit_model(home, habit)
    i = model.object_index("Book")
    p = habits.transition_matrices(home, habit, "Book")
    m = model.background_marginal(i, 0).copy()
    for t in range(100):
        np.testing.assert_allclose(model.background_marginal(i, t), m, atol=1e-12)
        m = m @ p[t]
    for tau, tau_f in ((5, 5), (20, 23), (30, 80), (400, 671)):
        b = np.eye(len(m))[2]
        for t in range(tau, tau_f):
            b = b @ p[t]
        np.testing.assert_allclose(model.background_from(i, 2, tau, tau_f), b, atol=1e-12)


def test_the_balanced_hour_tells_where_a_thing_lies():
    """Habit 2's phases: at a long horizon the place depends on the hour of day, so a clock-blind prior
    cannot match the posterior. Habit 1 moves things so rarely that its day and night places mix into
    one two-place spread (a little clock signal); with one phase (habit 3) the marginal is the same all
    day. The figure is the total-variation gap between the noon and the 3 am background marginals."""
    home = home_b()
    for habit, low, high in ((1, 0.02, 0.2), (2, 0.3, 1.0), (3, -1.0, 1e-12)):
        model = habits.habit_model(home, habit)
        i = model.object_index("Book")
        days = [model.background_marginal(i, d * 24 + 12) for d in range(7, 14)]
        nights = [model.background_marginal(i, d * 24 + 3) for d in range(7, 14)]
        gap = 0.5 * np.abs(np.mean(days, 0) - np.mean(nights, 0)).sum()
        assert low < gap <= high, (habit, gap)


def test_the_three_habits_are_measurably_distinct():
    homes = [generate_home(seed) for seed in range(6)]
    s = {habit: habit_statistics(homes, habit) for habit in habits.HABITS}
    assert s[1]["dwell_h"] > 2 * s[2]["dwell_h"] > 2 * s[3]["dwell_h"]
    assert s[1]["moves_per_day"] < s[2]["moves_per_day"] < s[3]["moves_per_day"]
    assert s[2]["entropy_bits"] > max(s[1]["entropy_bits"], s[3]["entropy_bits"])
    assert s[1]["moved_24h"] < s[2]["moved_24h"] < s[3]["moved_24h"]


def _share_on(home, habit, cls, hours, receptacle_cls, rollouts=200):
    i = [o.cls for o in home.objects].index(cls)
    assignment, _ = sample_assignments(home, habit, np.random.default_rng(3), rollouts)
    on = np.array([r.cls == receptacle_cls for r in home.receptacles])
    return on[assignment[:, hours, i]].mean()


@pytest.mark.parametrize("habit", sorted(habits.HABITS))
def test_routines_are_per_class_and_the_layout_picks_the_instance(habit):
    """In two different layouts: the phone goes to the side table by the bed for the night, the laptop to
    the bedroom desk for work, and their background favourite is of the same type."""
    sleep, work = habits.ACTIVITIES.index("sleep"), habits.ACTIVITIES.index("work")
    favourite_types = []
    for home, bedside in ((home_a(), 1), (home_b(), 2)):
        model = habits.habit_model(home, habit)
        phone, laptop = model.object_index("CellPhone"), model.object_index("Laptop")
        night = model.use_dist[phone][sleep]
        day = model.use_dist[laptop][work]
        if habit != 2:  # balanced spreads over the relevant places on purpose
            assert model.candidates[phone][np.argmax(night)] == bedside
            desk = home.receptacles[model.candidates[laptop][np.argmax(day)]]
            assert desk.cls == "Desk" and home.rooms[desk.room].type == "Bedroom"
        assert night[list(model.candidates[phone]).index(bedside)] > 0
        favourite_types.append(home.receptacles[model.candidates[phone][np.argmax(model.home_dist[phone])]].cls)
        nights, mornings = [d * 24 + 3 for d in range(5)], [d * 24 + 10 for d in range(5)]
        assert (
            _share_on(home, habit, "CellPhone", nights, "SideTable")
            > _share_on(home, habit, "CellPhone", mornings, "SideTable") + 0.1
        )
    if habit != 2:
        assert favourite_types[0] == favourite_types[1] == "Desk"


def test_a_layout_tie_is_broken_by_the_home_seed():
    """Two side tables flanking a bed: which one is favoured differs between homes, not within one."""

    def flanked(seed):
        return hand_built_home(
            seed,
            [("Bedroom", (0, 0, 6, 4)), ("LivingRoom", (6, 0, 10, 4))],
            [
                ("Bed", 0, 3.0, 2.0, 1.4, 2.2, 0.55),
                ("SideTable", 0, 1.95, 2.9, 0.5, 0.4, 0.6),
                ("SideTable", 0, 4.05, 2.9, 0.5, 0.4, 0.6),
                ("Desk", 0, 3.0, 0.4, 1.4, 0.6, 0.78),
                ("Sofa", 1, 8.0, 3.4, 2.2, 0.9, 0.45),
                ("CoffeeTable", 1, 8.0, 2.0, 1.1, 0.6, 0.44),
            ],
        )

    favourites = {int(np.argmin(habits.favour_order(flanked(seed))[[1, 2]])) for seed in range(12)}
    assert favourites == {0, 1}
    np.testing.assert_array_equal(habits.favour_order(flanked(3)), habits.favour_order(flanked(3)))


def test_bad_input_says_what_to_change():
    home = home_a()
    with pytest.raises(ValueError, match="choose one of 1, 2, 3"):
        simulate(home, 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="has no 'Apple'"):
        posterior(home, 1, "Apple", np.zeros(4, dtype=int), 0, 1)
    with pytest.raises(ValueError, match="cannot hold it"):
        posterior(home, 1, "Laptop", np.array([3, 3, 99, 3]), 0, 1)
    with pytest.raises(ValueError, match="tau_f"):
        posterior(home, 1, "Laptop", np.array([3, 3, 3, 3]), 10, 5)
