"""The planner on top of free space: geodesic paths, simplified polylines, plans and viewing poses
(free space itself: tests/sim/test_freespace.py)."""

import math

from sim.freespace import reachable_receptacles
from sim.homes import generate_home

import numpy as np
import pytest

from robots.planner import VIEWING_DISTANCE, OccupancyGrid


def test_geodesic_distance_goes_around_the_wall(corridor):
    grid = OccupancyGrid(*corridor())
    start, goal = (1.0, 1.0), (5.0, 1.0)
    path = grid.shortest_path(start, goal)
    assert path is not None
    assert path[:, 1].max() > 2.0  # through the gap
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    field = grid.distance_field(start)
    assert abs(field[grid.raster.cell_of(goal)] - length) < 0.05
    # Around the wall end: at least the two straight legs via the gap's free band (y >= 2.325).
    assert length > 2 * np.hypot(2.0, 1.325) - 0.05


def test_unreachable_goal(corridor):
    blocked = OccupancyGrid(*corridor())
    blocked.obstacles[blocked.raster.slices((2.9, 0.0, 3.1, 3.0))] = True
    blocked.__post_init__()
    assert blocked.shortest_path((1.0, 1.0), (5.0, 1.0)) is None
    assert np.isinf(blocked.distance_field((1.0, 1.0))[blocked.raster.cell_of((5.0, 1.0))])


def _length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def test_simplified_path_is_a_short_free_polyline(corridor):
    grid = OccupancyGrid(*corridor())
    start, goal = (1.0, 1.0), (5.0, 1.0)
    raw = grid.shortest_path(start, goal)
    simple = grid.simplify(raw)
    assert len(simple) <= 5 < len(raw)
    assert np.array_equal(simple[0], raw[0]) and np.array_equal(simple[-1], raw[-1])
    assert all(grid.segment_clear(a, b) for a, b in zip(simple, simple[1:]))
    # The true geodesic: two straight legs to the corner of the free band at the wall end.
    corner = (3.0, 2.0 + grid.inflation)
    geodesic = np.hypot(corner[0] - start[0], corner[1] - start[1]) + np.hypot(goal[0] - corner[0], goal[1] - corner[1])
    assert geodesic - 0.05 < _length(simple) < min(geodesic * 1.05, _length(raw) - 0.1)


def test_plan_starts_at_the_robot_and_snaps_bad_ends(corridor):
    grid = OccupancyGrid(*corridor())
    path = grid.plan((1.0, 1.0), (5.0, 1.0))
    assert np.allclose(path[0], (1.0, 1.0)) and np.allclose(path[-1], (5.0, 1.0))
    assert len(path) <= 6
    # The robot pressed against the wall, the goal inside it: joined to and ended on free cells.
    pressed = grid.plan((2.8, 1.0), (3.0, 1.0))
    assert np.allclose(pressed[0], (2.8, 1.0)) and grid.is_free(pressed[1]) and grid.is_free(pressed[-1])
    assert np.allclose(pressed[-1], grid.nearest_free((3.0, 1.0)))


def _walled_grid(corridor):
    """The corridor grid whose middle wall (and outer walls) hide what is behind them."""
    grid = OccupancyGrid(*corridor())
    grid.view_blockers = grid.obstacles.copy()
    return grid


def test_viewing_pose_sees_the_goal_from_its_own_side_of_the_wall(corridor):
    grid = _walled_grid(corridor)
    goal = (3.6, 1.0, 0.8)
    x, y, yaw = grid.viewing_pose(goal, from_xy=(1.0, 1.0))
    assert grid.is_free((x, y)) and grid.component_of((x, y)) == grid.main_component
    assert np.hypot(goal[0] - x, goal[1] - y) <= VIEWING_DISTANCE
    assert x > 3.05  # not just across the wall, where it is geodesically nearer but cannot see
    assert abs(yaw - math.atan2(goal[1] - y, goal[0] - x)) < 1e-9
    # Without view blockers the nearest stand is on the robot's side, through the wall.
    open_grid = OccupancyGrid(*corridor())
    assert open_grid.viewing_pose(goal, from_xy=(1.0, 1.0))[0] < 3.0


def test_viewing_pose_is_the_geodesically_nearest_candidate(corridor):
    grid = _walled_grid(corridor)
    goal = (4.5, 2.2)
    near_gap = grid.viewing_pose(goal, from_xy=(1.0, 1.0))
    from_right = grid.viewing_pose(goal, from_xy=(5.5, 0.5))
    field = grid.distance_field((1.0, 1.0))
    assert field[grid.raster.cell_of(near_gap[:2])] < field[grid.raster.cell_of(from_right[:2])]
    assert np.hypot(*(near_gap[:2] - goal)) <= VIEWING_DISTANCE
    assert np.hypot(*(from_right[:2] - goal)) <= VIEWING_DISTANCE


def test_viewing_pose_bad_input(corridor):
    grid = _walled_grid(corridor)
    # A goal deep inside a 2.4 m block: no free cell within 1 m, so the nearest free cell.
    grid.obstacles[grid.raster.slices((3.6, 0.0, 6.0, 2.4))] = True
    grid.__post_init__()
    pose = grid.viewing_pose((4.8, 0.6))
    assert grid.is_free(pose[:2]) and np.allclose(pose[:2], grid.nearest_free((4.8, 0.6)))
    with pytest.raises(ValueError, match="outside the home"):
        grid.viewing_pose((40.0, 1.0, 0.5))
    with pytest.raises(ValueError, match="finite"):
        grid.viewing_pose((np.inf, 1.0))


def test_every_receptacle_of_a_home_can_be_viewed():
    home = generate_home(3)
    grid = OccupancyGrid.from_home(home)
    start = grid.nearest_free(home.receptacles[0].box[:2])
    for rec, ok in zip(home.receptacles, reachable_receptacles(home, grid)):
        top = (rec.box[0], rec.box[1], rec.surface[4])
        x, y, _ = grid.viewing_pose(top, from_xy=start)
        assert grid.component_of((x, y)) == grid.main_component
        if ok:
            assert np.hypot(top[0] - x, top[1] - y) <= VIEWING_DISTANCE, rec
    with pytest.raises(ValueError, match="outside the home"):
        grid.viewing_pose((grid.raster.origin[0] + 0.1, grid.raster.origin[1] + 0.1))
