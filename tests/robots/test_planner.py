import numpy as np

from robots.planner import ROBOT_RADIUS, OccupancyGrid
from sim.raster import Raster


def _corridor_grid():
    """A 6 x 3 m room with a wall across the middle that leaves a 1 m gap at the top."""
    raster = Raster((0.0, 0.0), 0.05, (120, 60))
    obstacles = np.zeros(raster.shape, dtype=bool)
    obstacles[[0, -1], :] = True
    obstacles[:, [0, -1]] = True
    obstacles[raster.slices((2.95, 0.0, 3.05, 2.0))] = True
    return OccupancyGrid(raster, obstacles)


def test_inflation_keeps_the_robot_radius_clear():
    grid = _corridor_grid()
    assert not grid.is_free((3.0, 1.0))
    assert not grid.is_free((3.0 - ROBOT_RADIUS, 1.0))
    assert grid.is_free((1.0, 1.5))


def test_geodesic_distance_goes_around_the_wall():
    grid = _corridor_grid()
    start, goal = (1.0, 1.0), (5.0, 1.0)
    path = grid.shortest_path(start, goal)
    assert path is not None
    assert path[:, 1].max() > 2.0  # through the gap
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    field = grid.distance_field(start)
    assert abs(field[grid.raster.cell_of(goal)] - length) < 0.05
    # Around the wall end: at least the two straight legs via the gap's free band (y >= 2.325).
    assert length > 2 * np.hypot(2.0, 1.325) - 0.05


def test_unreachable_goal():
    blocked = _corridor_grid()
    blocked.obstacles[blocked.raster.slices((2.9, 0.0, 3.1, 3.0))] = True
    blocked.__post_init__()
    assert blocked.shortest_path((1.0, 1.0), (5.0, 1.0)) is None
    assert np.isinf(blocked.distance_field((1.0, 1.0))[blocked.raster.cell_of((5.0, 1.0))])
