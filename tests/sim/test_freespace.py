"""Free space for the robot's centre: inflation, components, the nearest free cell, approach points and
which receptacles the robot can reach."""

from sim.freespace import APPROACH_DISTANCE, ROBOT_RADIUS, FreeSpace, approach_points, reachable_receptacles
from sim.homes import generate_home

import numpy as np
import pytest


def test_inflation_keeps_the_robot_radius_clear(corridor):
    space = FreeSpace(*corridor())
    assert not space.is_free((3.0, 1.0))
    assert not space.is_free((3.0 - ROBOT_RADIUS, 1.0))
    assert space.is_free((1.0, 1.5))
    assert space.component_of((1.0, 1.5)) == space.component_of((5.0, 1.5)) == space.main_component  # the gap
    assert space.component_of((3.0, 1.0)) == 0


def test_nearest_free_is_the_closest_free_cell_of_the_main_component(corridor):
    space = FreeSpace(*corridor())
    inside_wall = space.nearest_free((3.0, 1.0))
    assert space.is_free(inside_wall)
    assert abs(abs(inside_wall[0] - 3.0) - (0.05 + space.inflation)) < 0.06
    far_away = space.nearest_free((50.0, -20.0))
    assert space.component_of(far_away) == space.main_component
    assert np.allclose(space.nearest_free((1.01, 1.01)), (1.025, 1.025))  # a free point: its own cell
    with pytest.raises(ValueError, match="not finite"):
        space.nearest_free((np.nan, 1.0))


def test_a_walled_off_room_is_not_the_main_component(corridor):
    raster, obstacles = corridor()
    obstacles[raster.slices((2.95, 0.0, 3.05, 3.0))] = True  # close the gap: two rooms, the left one larger
    obstacles[raster.slices((4.0, 0.0, 4.1, 3.0))] = True
    space = FreeSpace(raster, obstacles)
    assert space.component_of((1.0, 1.0)) == space.main_component != space.component_of((5.0, 1.0)) != 0
    assert space.nearest_free((5.0, 1.0))[0] < 3.0  # the nearest free cell of the main component


def test_approach_points_stand_in_front_of_the_front_face():
    home = generate_home(3)
    directions = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}
    for rec in home.receptacles:
        points = approach_points(rec)
        centre, size = np.array(rec.box[:2]), np.array(rec.box[3:5])
        if rec.cls == "Chair":
            assert len(points) >= 4
            continue
        forward = np.array(directions[rec.facing], dtype=float)
        ahead = (points - centre) @ forward
        np.testing.assert_allclose(ahead, np.abs(forward) @ size / 2 + APPROACH_DISTANCE)
        lateral = (points - centre) @ forward[::-1]
        assert np.abs(lateral).max() <= np.abs(forward[::-1]) @ size / 2  # within the front face's width


def test_blocking_a_front_makes_its_receptacle_and_what_stands_on_it_unreachable():
    home = generate_home(3)
    space = FreeSpace.from_home(home)
    assert reachable_receptacles(home, space).all()
    counter = next(r for r in home.receptacles if any(c.parent == r.index for c in home.receptacles))
    obstacles = space.obstacles.copy()
    for point in approach_points(counter):
        obstacles[space.raster.cell_of(point)] = True
    blocked = reachable_receptacles(home, FreeSpace(space.raster, obstacles, space.inflation))
    on_top = [r.index for r in home.receptacles if r.parent == counter.index]
    assert not blocked[counter.index] and not blocked[on_top].any()
    assert blocked.sum() == len(home.receptacles) - 1 - len(on_top)


def test_no_free_space_reaches_nothing():
    home = generate_home(3)
    space = FreeSpace.from_home(home)
    walled = FreeSpace(space.raster, np.ones_like(space.obstacles))
    assert walled.main_component == 0 and not reachable_receptacles(home, walled).any()
    with pytest.raises(ValueError, match="no free cell"):
        walled.nearest_free((1.0, 1.0))
