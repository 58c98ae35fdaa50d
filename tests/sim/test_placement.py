"""Placement: objects on their surface, never overlapping, from a stable field with an exact density."""

from __future__ import annotations

from sim import habits, placement, placement_driver, surfaces
from sim.homes import generate_home
from sim.homespec import boxes_overlap
from sim.trajectory import sample_assignments, simulate

import numpy as np
import pytest


def _check_boxes(home, assignment, boxes):
    """Every box inside its receptacle's top surface, resting on it, clear of the others and of the
    small receptacles standing there."""
    for t in range(len(assignment)):
        for i in range(len(home.objects)):
            rec = home.receptacles[assignment[t, i]]
            x0, y0, x1, y1, z = rec.surface
            cx, cy, cz, sx, sy, sz = boxes[t, i]
            assert x0 - 1e-9 <= cx - sx / 2 and cx + sx / 2 <= x1 + 1e-9, (t, i)
            assert y0 - 1e-9 <= cy - sy / 2 and cy + sy / 2 <= y1 + 1e-9, (t, i)
            assert cz - sz / 2 == pytest.approx(z)
            for j in range(i):
                if assignment[t, j] == assignment[t, i]:
                    assert not boxes_overlap(tuple(boxes[t, i]), tuple(boxes[t, j])), (t, i, j)
            for child in home.receptacles:
                if child.parent == rec.index:
                    lifted = (cx, cy, child.box[2], sx, sy, child.box[5])  # compare footprints only
                    assert not boxes_overlap(lifted, child.box), (t, i, child.index)


@pytest.mark.parametrize("seed", [0, 3, 20])
def test_every_hour_every_object_is_on_its_surface_and_alone(seed):
    home = generate_home(seed)
    for habit in habits.HABITS:
        traj = simulate(home, habit, np.random.default_rng([seed, habit]))
        _check_boxes(home, traj.assignment, traj.boxes)


def test_objects_stay_put_while_on_the_same_receptacle():
    home = generate_home(3)
    traj = simulate(home, 3, np.random.default_rng(0))
    same = traj.assignment[1:] == traj.assignment[:-1]
    np.testing.assert_array_equal(traj.boxes[1:][same], traj.boxes[:-1][same])
    assert (~same).any() and not np.allclose(traj.boxes[1:][~same][:, :2], traj.boxes[:-1][~same][:, :2])


def test_every_admitted_object_fits_at_once():
    """The worst case: every object a surface admits stands there together, arriving in random order."""
    rng = np.random.default_rng(0)
    for seed in range(8):
        home = generate_home(seed)
        plan = surfaces.surface_plan(home)
        for rec in {rec for _, rec in plan.slots}:
            members = plan.admitted(rec)
            for _ in range(5):
                placed = []
                for i in rng.permutation(members):
                    others = [plan.slots[j, rec] for j in members if j != i]
                    placed.append(placement.sample_on_receptacle(home, rec, home.objects[i].size, rng, placed, others))
                for a in range(len(placed)):
                    for b in range(a):
                        assert not boxes_overlap(placed[a], placed[b]), (seed, rec)


def test_density_is_normalised_and_sampling_follows_it():
    home = generate_home(0)
    rec = max(home.receptacles, key=lambda r: (r.surface[2] - r.surface[0]) * (r.surface[3] - r.surface[1]))
    size = (0.1, 0.12, 0.05)
    x0, y0, x1, y1, _ = rec.surface
    xs = np.linspace(x0 + 0.05, x1 - 0.05, 401)
    ys = np.linspace(y0 + 0.06, y1 - 0.06, 401)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    f = placement.placement_density(home, rec.index, size, np.stack([gx, gy], axis=-1))
    cell = (xs[1] - xs[0]) * (ys[1] - ys[0])
    assert f.sum() * cell == pytest.approx(1.0, abs=0.02)
    rng = np.random.default_rng(1)
    samples = np.array([placement.sample_on_receptacle(home, rec.index, size, rng)[:2] for _ in range(3000)])
    expected = np.array([(f * gx).sum(), (f * gy).sum()]) / f.sum()
    assert np.allclose(samples.mean(axis=0), expected, atol=0.03 * max(x1 - x0, y1 - y0))
    # A hotspot field is not uniform: the densest tenth of the surface holds well over a tenth of the mass.
    top = np.sort(f.ravel())[::-1]
    assert top[: top.size // 10].sum() / top.sum() > 0.2


def test_hotspots_are_stable_per_home_and_receptacle():
    a, b = placement.placement_fields(generate_home(5)), placement.placement_fields(generate_home(5))
    other = placement.placement_fields(generate_home(6))
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.centres, fb.centres)
        np.testing.assert_array_equal(fa.weights, fb.weights)
    assert not np.array_equal(a[0].centres, other[0].centres)


def test_too_large_an_object_is_refused_with_the_reason():
    home = generate_home(0)
    rec = home.receptacles[0]
    with pytest.raises(surfaces.PlacementError, match="does not fit"):
        placement.sample_on_receptacle(home, rec.index, (5.0, 5.0, 0.1), np.random.default_rng(0))


def test_the_fast_paths_equal_the_reference_computations():
    """Generation inverts the CDF itself and factors the grid density; both equal the plain versions."""
    for seed in range(50):
        p = np.random.default_rng(seed).dirichlet(np.ones(1 + seed % 7))
        for n in (None, 32):
            a = placement.choice_index(np.random.default_rng([seed, 1]), p, n)
            b = np.random.default_rng([seed, 1]).choice(len(p), size=n, p=p)
            np.testing.assert_array_equal(a, b)
    home = generate_home(3)
    for fld, rec in zip(placement.placement_fields(home), home.receptacles):
        footprint = (0.6 * (rec.surface[2] - rec.surface[0]), 0.3 * (rec.surface[3] - rec.surface[1]))
        sampler = fld.sampler(footprint)
        xs, ys, f = sampler.grid_density(np.array([sampler.rect[0] + 0.013]), np.array([]))
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        np.testing.assert_allclose(f, fld.density(footprint, np.stack([gx, gy], axis=-1)), rtol=1e-12, atol=0)
        assert f.shape == (len(sampler.grid_x) + 1, len(sampler.grid_y))


def test_rest_on_nearest_surface_moves_points_onto_the_tops_the_object_fits():
    surfaces = np.array(
        [
            [0.0, 0.0, 1.0, 0.5, 0.75],  # a table top
            [3.0, 0.0, 3.2, 0.2, 0.40],
        ]
    )  # a stool, too small for the object
    size = (0.3, 0.2, 0.1)
    points = np.array(
        [
            [0.5, 0.25, 0.9],  # above the table: dropped onto it
            [1.4, 0.25, 0.8],  # beside it: pulled in until the footprint is on the top
            [3.1, 0.1, 0.45],
        ]
    )  # over the stool, where it does not fit: to the table
    rested = placement.rest_on_nearest_surface(points, size, surfaces)
    np.testing.assert_allclose(rested, [[0.5, 0.25, 0.8], [0.85, 0.25, 0.8], [0.85, 0.1, 0.8]])
    # the object turned by 90 degrees where only that way round fits
    narrow = np.array([[0.0, 0.0, 0.25, 1.0, 0.5]])
    np.testing.assert_allclose(placement.rest_on_nearest_surface([[0.0, 0.0, 0.0]], size, narrow), [[0.1, 0.15, 0.55]])
    # nowhere to rest: the points come back as they were
    np.testing.assert_array_equal(placement.rest_on_nearest_surface(points, (5.0, 5.0, 0.1), surfaces), points)


def _numpy_trajectory(home, assignment, rng):
    """trajectory_boxes placement by placement with numpy (`place_objects`, then `_move` each hour with a move)."""
    surf, sizes = placement._surfaces(home), [o.size for o in home.objects]
    out = np.zeros(assignment.shape + (6,))
    boxes = placement.place_objects(home, assignment[0], rng)
    rects = placement._rects(boxes)
    out[0] = boxes
    moves = assignment[1:] != assignment[:-1]
    for t in range(1, len(assignment)):
        if moves[t - 1].any():
            placement._move(surf, sizes, assignment[t], rng, boxes, rects, ~moves[t - 1], np.flatnonzero(moves[t - 1]))
        out[t] = boxes
    return out


@pytest.mark.parametrize("guard", [None, 1.0])
def test_the_compiled_trajectory_is_numpys_placement_value_for_value(guard, monkeypatch):
    """The compiled loop gives numpy's boxes bit for bit and leaves the generator where numpy does; with
    guard 1 every grid fallback is redrawn by numpy from the same random number."""
    fallbacks = []
    grid_centre = placement._grid_centre
    monkeypatch.setattr(placement, "_grid_centre", lambda *a: fallbacks.append(1) or grid_centre(*a))
    for seed, habit in [(0, 3), (4, 1), (7, 2)]:
        home = generate_home(seed)
        rng = np.random.default_rng([habit, seed])
        assignment, _ = sample_assignments(home, habit, rng)
        state, before = rng.bit_generator.state, len(fallbacks)
        expected = _numpy_trajectory(home, assignment[0], rng)
        after = rng.random(3)
        rng.bit_generator.state = state
        drawn = len(fallbacks) - before
        got = placement_driver.trajectory_boxes(home, assignment[0], rng, guard=guard)
        assert got.dtype == expected.dtype and np.array_equal(got.view(np.int64), expected.view(np.int64)), (
            seed,
            habit,
        )
        np.testing.assert_array_equal(rng.random(3), after)
        if guard == 1.0:
            assert len(fallbacks) - before == 2 * drawn > 0  # numpy drew every fallback again, and there were some
