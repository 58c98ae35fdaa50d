"""Plan + follow in a generated home: arrival at a receptacle's viewing pose, bad goals, the budget."""

import sim  # noqa: F401
from sim.homes import generate_home
from sim.mjcf import home_spec

import mujoco
import numpy as np
import pytest

from robots.follower import FollowStatus
from robots.navigation import navigate, turn_to
from robots.planner import OccupancyGrid
from robots.tiago import attach_robot


@pytest.fixture(scope="module")
def home_world():
    home = generate_home(3)
    grid = OccupancyGrid.from_home(home)
    start = grid.nearest_free(home.receptacles[0].box[:2])
    spec = home_spec(home)
    names = attach_robot(spec, start[0], start[1], 0.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return home, grid, model, data, names.bind(model)


def _reset(model, data):
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)


def test_navigate_to_the_farthest_receptacle_view(home_world):
    home, grid, model, data, robot = home_world
    _reset(model, data)
    start = robot.base_pose(data)[:2]
    field = grid.distance_field(start)
    views = [grid.viewing_pose((*r.box[:2], r.surface[4]), from_xy=start) for r in home.receptacles]
    goal = max(views, key=lambda v: field[grid.raster.cell_of(v[:2])])
    nav = navigate(model, data, robot, grid, goal[:2], max_ticks=1000)
    assert nav.follow.status is FollowStatus.ARRIVED and nav.reached(0.15)
    assert nav.planned_length > 3.0
    assert nav.follow.path_length < 1.15 * nav.planned_length
    assert nav.follow.max_penetration < 1e-3
    assert turn_to(model, data, robot, goal[2]) < 50
    assert abs((robot.base_pose(data)[2] - goal[2] + np.pi) % (2 * np.pi) - np.pi) < 0.06


def test_goal_inside_furniture_ends_at_the_nearest_free_cell(home_world):
    home, grid, model, data, robot = home_world
    _reset(model, data)
    sofa = max((r for r in home.receptacles if r.parent == -1), key=lambda r: r.box[3] * r.box[4])
    nav = navigate(model, data, robot, grid, sofa.box[:2], max_ticks=1000)
    assert np.allclose(nav.planned[-1], grid.nearest_free(sofa.box[:2]))
    assert nav.reached() and nav.follow.max_penetration < 1e-3


def test_navigation_ends_within_its_budget(home_world):
    home, grid, model, data, robot = home_world
    _reset(model, data)
    far = grid.raster.centres(np.argwhere(grid.components == grid.main_component))[-1]
    nav = navigate(model, data, robot, grid, far, max_ticks=7)
    assert nav.follow.status is FollowStatus.OUT_OF_BUDGET and nav.follow.ticks == 7 and not nav.reached()
