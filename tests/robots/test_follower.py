"""Path following: pursuit maths, path following, stuck recovery."""

import math

import mujoco
import numpy as np
import pytest

from robots import tiago
from robots.follower import (
    FollowerConfig,
    FollowStatus,
    PathFollower,
    PathSegments,
    arc_lengths,
    follow_path,
    pursuit_curvature,
    rotation_speed,
    stopping_speed,
    to_robot_frame,
)
from robots.stepping import TICK_S
from tests.robots.test_stepping import room

LIMITS = tiago.PMB2_LIMITS
TOL = 1e-9
L_PATH = np.array([[1.0, 0.8], [1.0, 3.0], [5.0, 3.0]])


def distance_to_path(path: np.ndarray, points: np.ndarray) -> np.ndarray:
    arcs = arc_lengths(path)
    segments = PathSegments.of(path, arcs)
    dense = np.array([segments.point_at(s) for s in np.arange(0.0, arcs[-1] + 0.005, 0.005)])
    return np.linalg.norm(points[:, None, :] - dense[None], axis=2).min(axis=1)


def assert_within_limits(commands: np.ndarray, tick_s: float = TICK_S):
    v, omega = commands[:, 0], commands[:, 1]
    assert v.max() <= LIMITS.v_max + TOL and v.min() >= LIMITS.v_min - TOL
    assert np.abs(omega).max() <= LIMITS.omega_max + TOL
    steps = np.diff(np.vstack([[0.0, 0.0], commands]), axis=0)
    assert np.abs(steps[:, 0]).max() <= LIMITS.accel * tick_s + TOL
    assert np.abs(steps[:, 1]).max() <= LIMITS.alpha * tick_s + TOL


# --- pure maths ------------------------------------------------------------------------------


def test_path_geometry():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    arcs = arc_lengths(path)
    np.testing.assert_allclose(arcs, [0.0, 2.0, 3.0])
    segments = PathSegments.of(path, arcs)
    np.testing.assert_allclose(segments.point_at(2.5), [2.0, 0.5])
    np.testing.assert_allclose(segments.point_at(9.0), [2.0, 1.0])
    assert segments.project(np.array([1.0, 0.3]), 0.0, 3.0) == pytest.approx(1.0)
    # The window keeps the projection from jumping ahead to a nearer later part of the path.
    assert segments.project(np.array([1.9, 0.6]), 0.0, 1.5) == pytest.approx(1.5)
    assert segments.project(np.array([1.9, 0.6]), 0.0, 3.0) == pytest.approx(2.6)


def test_pursuit_curvature_is_the_arc_through_the_point():
    assert pursuit_curvature(np.array([1.0, 1.0])) == pytest.approx(1.0)  # quarter circle, r = 1
    assert pursuit_curvature(np.array([1.0, -1.0])) == pytest.approx(-1.0)
    assert pursuit_curvature(np.array([2.0, 0.0])) == 0.0
    local = to_robot_frame(np.array([1.0, 1.0, math.pi / 2]), np.array([1.0, 2.0]))
    np.testing.assert_allclose(local, [1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("distance", [0.01, 0.3, 2.0])
def test_stopping_speed_stops_within_the_distance_with_a_tick_of_latency(distance):
    speed = stopping_speed(distance, 0.5, 0.2)
    travelled = speed * 0.2  # one tick before the brake acts
    while speed > 0:  # then the setpoint ramps down at 0.5 m/s^2 within each tick
        next_speed = max(speed - 0.5 * 0.2, 0.0)
        ramp = (speed - next_speed) / 0.5
        travelled += (speed + next_speed) / 2 * ramp + next_speed * (0.2 - ramp)
        speed = next_speed
    assert travelled == pytest.approx(distance, abs=1e-9)
    assert rotation_speed(-3.0, LIMITS, 2.0, 0.2) == -LIMITS.omega_max


def test_bad_paths_are_refused():
    with pytest.raises(ValueError, match=r"\[start, goal\]"):
        PathFollower(np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="N >= 2"):
        PathFollower(np.array([[0.0, 0.0], [np.nan, 1.0]]))


# --- path following --------------------------------------------------------------------------


@pytest.mark.parametrize("timestep", [0.002, 0.005])
def test_follows_an_l_shaped_path_around_the_obstacle(timestep):
    model, data, robot = room(*L_PATH[0], 0.0, timestep)
    result = follow_path(model, data, robot, L_PATH, max_ticks=150)
    assert result.status is FollowStatus.ARRIVED
    assert np.linalg.norm(result.poses[-1, :2] - L_PATH[-1]) < FollowerConfig().goal_tolerance
    assert distance_to_path(L_PATH, result.poses[:, :2]).max() < 0.1
    assert result.path_length == pytest.approx(arc_lengths(L_PATH)[-1], rel=0.05)
    assert result.max_penetration == 0.0  # the path is clear: not a single contact
    assert_within_limits(result.commands)
    # The robot itself never goes faster than allowed either (servo overshoot included).
    speeds = np.diff(result.poses[:, :2], axis=0) / TICK_S
    assert np.linalg.norm(speeds, axis=1).max() <= 0.5 + 0.01  # default cruise speed
    # It starts facing +x with the path going +y: it turns in place first.
    assert result.statuses[0] is FollowStatus.ROTATING and result.commands[0, 0] == 0.0


def test_follows_random_polylines_and_grid_staircases():
    model, data, robot = room(0.0, 0.0, 0.0, boxes=())
    rng = np.random.default_rng(11)
    for trial in range(10):
        mujoco.mj_resetData(model, data)
        robot.set_base_pose(data, 0.0, 0.0, rng.uniform(-math.pi, math.pi))
        corners = np.cumsum(np.vstack([[0.0, 0.0], rng.uniform(-3.0, 3.0, (rng.integers(2, 5), 2))]), axis=0)
        path = corners
        if trial % 2:  # the 5 cm cells a grid planner returns, unsmoothed
            arcs = arc_lengths(corners)
            dense = np.array([PathSegments.of(corners, arcs).point_at(s) for s in np.arange(0.0, arcs[-1], 0.05)])
            path = np.vstack([np.round(dense / 0.05) * 0.05, corners[-1]])
        result = follow_path(model, data, robot, path, max_ticks=400)
        assert result.status is FollowStatus.ARRIVED, f"trial {trial}"
        assert distance_to_path(path, result.poses[:, :2]).max() < 0.2
        assert_within_limits(result.commands)


def test_goal_behind_turns_in_place_then_drives():
    model, data, robot = room(3.0, 3.2, 0.0)
    path = np.array([[3.0, 3.2], [1.0, 3.2]])
    result = follow_path(model, data, robot, path, max_ticks=100)
    assert result.status is FollowStatus.ARRIVED
    rotating = [s is FollowStatus.ROTATING for s in result.statuses]
    turn_ticks = rotating.index(False)
    assert turn_ticks > 5
    assert np.abs(result.poses[: turn_ticks + 1, :2] - path[0]).max() < 0.01
    assert_within_limits(result.commands)


def test_out_of_budget_ends_on_time():
    model, data, robot = room(*L_PATH[0], 0.0)
    result = follow_path(model, data, robot, L_PATH, max_ticks=20)
    assert result.status is FollowStatus.OUT_OF_BUDGET and result.ticks == 20


def test_stuck_against_a_wall_backs_off_and_asks_for_a_replan():
    model, data, robot = room(1.0, 3.0, 0.0)
    through_wall = np.array([[1.0, 3.0], [8.0, 3.0]])
    result = follow_path(model, data, robot, through_wall, max_ticks=200)
    assert result.status is FollowStatus.NEEDS_REPLAN and result.ticks < 100
    closest = result.poses[:, 0].max()
    assert closest == pytest.approx(6.0 - tiago.BASE_RADIUS, abs=0.01)  # pressed on the wall ...
    assert result.max_penetration < 0.01  # ... without going into it
    assert FollowStatus.RECOVERING in result.statuses
    assert closest - result.poses[-1, 0] >= FollowerConfig().backoff_distance - 0.01  # backed off
    assert_within_limits(result.commands)


def test_replan_callback_gets_the_robot_home():
    model, data, robot = room(1.0, 3.0, 0.0)
    asked_from = []

    def replan(pose):
        asked_from.append(pose)
        return np.array([pose[:2], [4.0, 3.0]])

    result = follow_path(model, data, robot, np.array([[1.0, 3.0], [8.0, 3.0]]), max_ticks=300, replan=replan)
    assert result.status is FollowStatus.ARRIVED and result.replans == 1
    assert asked_from[0][0] < 6.0 - tiago.BASE_RADIUS - 0.1
    assert np.linalg.norm(result.poses[-1, :2] - [4.0, 3.0]) < 0.1
