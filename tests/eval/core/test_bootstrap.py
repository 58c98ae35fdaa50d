"""The bootstrap over homes: the units of a home resampled together, a fixed seed, the run's mean."""

import itertools

import numpy as np
import pytest

from eval.core.bootstrap import describe, home_intervals, home_means, interval_record

# Three homes of unequal size: A's three units are 0, B's one unit is 1, C's two units are 10.
THREE_HOMES = {"values": [0.0, 0.0, 0.0, 1.0, 10.0, 10.0], "homes": ["A", "A", "A", "B", "C", "C"]}


def _cluster_means() -> set[float]:
    """By hand: the mean over the units of every draw of 3 homes with replacement (27 ordered draws)."""
    units = {"A": [0.0, 0.0, 0.0], "B": [1.0], "C": [10.0, 10.0]}
    return {
        round(sum(sum(units[h]) for h in draw) / sum(len(units[h]) for h in draw), 9)
        for draw in itertools.product(units, repeat=3)
    }


def test_homes_that_are_alike_give_a_zero_width_interval():
    values = [0.25, 0.75] * 5  # five homes of the same two units
    homes = np.repeat(np.arange(5), 2)
    (low, high) = home_intervals({"x": values}, homes)["x"]
    assert low == pytest.approx(0.5, abs=1e-12) and high == pytest.approx(0.5, abs=1e-12)


def test_a_home_is_resampled_with_all_its_units():
    """Every bound is a mean some draw of whole homes gives (resampling units alone would give others, such as
    1/6); at 95 % the bounds are the extreme draws AAA and CCC, each 1/27 > 2.5 % likely."""
    possible = _cluster_means()
    for level in (0.5, 0.8, 0.95):
        low, high = home_intervals({"x": THREE_HOMES["values"]}, THREE_HOMES["homes"], level=level)["x"]
        assert round(low, 9) in possible and round(high, 9) in possible and low <= high
    assert home_intervals({"x": THREE_HOMES["values"]}, THREE_HOMES["homes"])["x"] == (0.0, 10.0)


def test_the_statistic_is_the_mean_over_units_and_with_strata_the_mean_of_their_means():
    assert home_means({"x": THREE_HOMES["values"]}, THREE_HOMES["homes"]) == {"x": 21.0 / 6}
    values, homes, habits = [1.0, 1.0, 1.0, 3.0, 5.0, 7.0], ["a", "a", "b", "b", "c", "d"], [1, 1, 1, 1, 2, 2]
    assert home_means({"x": values}, homes, habits) == {"x": (6.0 / 4 + 12.0 / 2) / 2}
    low, high = home_intervals({"x": values}, homes, habits)["x"]
    # Homes resampled within each habit: habit 1's mean is 1, 1.5 or 2 (aa, ab, bb), habit 2's 5, 6 or 7; each
    # extreme pair (aa with cc, bb with dd) is 1/16 > 2.5 % likely, so the 95 % bounds are (1 + 5) / 2 and (2 + 7) / 2.
    # Resampling across habits, or units instead of homes, gives other bounds.
    assert (low, high) == (3.0, 4.5)


def test_the_same_seed_gives_the_same_interval_and_every_column_one_interval():
    rng = np.random.default_rng(3)
    homes = np.repeat(np.arange(25), 20)
    columns = {"a": rng.random(500), "b": rng.normal(size=500)}
    first, again = home_intervals(columns, homes, seed=7), home_intervals(columns, homes, seed=7)
    assert first == again and first != home_intervals(columns, homes, seed=8)
    assert set(first) == {"a", "b"} and all(lo < home_means(columns, homes)[c] < hi for c, (lo, hi) in first.items())
    assert first["a"] == pytest.approx(home_intervals({"a": columns["a"]}, homes, seed=7)["a"], rel=1e-12)  # same draws


def test_the_record_names_the_method_and_needs_two_homes():
    record = interval_record({"x": THREE_HOMES["values"]}, THREE_HOMES["homes"], resamples=3000, seed=1)
    assert record == {**describe(3000, 1), "homes": 3, "bounds": {"x": [0.0, 10.0]}}
    assert describe() == {"interval": "95% percentile bootstrap over homes", "resamples": 2000, "seed": 0}
    assert interval_record({"x": [1.0, 2.0]}, ["A", "A"])["bounds"] is None


def test_units_and_homes_of_other_lengths_or_nan_are_refused():
    with pytest.raises(ValueError, match="give one a unit"):
        home_intervals({"x": [1.0, 2.0]}, ["A"])
    with pytest.raises(ValueError, match="NaN or inf"):
        home_intervals({"x": [1.0, float("nan")]}, ["A", "B"])
