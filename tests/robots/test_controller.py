"""Base control: pursuit maths, ticks under the PMB2 limits, path following, stuck recovery, scan."""

import math

import numpy as np
import pytest

from robots import controller as ctl
from robots import tiago
import mujoco

LIMITS = tiago.PMB2_LIMITS
TOL = 1e-9
# A 6 m x 4 m room (inner faces x = 0..6, y = 0..4) with a 1.2 m x 0.8 m box in the way.
WALLS = [([3.0, -0.05], [3.1, 0.05]), ([3.0, 4.05], [3.1, 0.05]),
         ([-0.05, 2.0], [0.05, 2.0]), ([6.05, 2.0], [0.05, 2.0])]
OBSTACLE = ([2.5, 1.6], [0.6, 0.4])
L_PATH = np.array([[1.0, 0.8], [1.0, 3.0], [5.0, 3.0]])


def room(x: float, y: float, yaw: float, timestep: float = 0.002, boxes=(*WALLS, OBSTACLE)):
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.worldbody.add_light(pos=[3, 2, 3], castshadow=False)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1])
    for (cx, cy), (hx, hy) in boxes:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, 0.5], pos=[cx, cy, 0.5])
    names = tiago.attach_robot(spec, x, y, yaw)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, names.bind(model)


def distance_to_path(path: np.ndarray, points: np.ndarray) -> np.ndarray:
    arcs = ctl.arc_lengths(path)
    segments = ctl.PathSegments.of(path, arcs)
    dense = np.array([segments.point_at(s) for s in np.arange(0.0, arcs[-1] + 0.005, 0.005)])
    return np.linalg.norm(points[:, None, :] - dense[None], axis=2).min(axis=1)


def assert_within_limits(commands: np.ndarray, tick_s: float = ctl.TICK_S):
    v, omega = commands[:, 0], commands[:, 1]
    assert v.max() <= LIMITS.v_max + TOL and v.min() >= LIMITS.v_min - TOL
    assert np.abs(omega).max() <= LIMITS.omega_max + TOL
    steps = np.diff(np.vstack([[0.0, 0.0], commands]), axis=0)
    assert np.abs(steps[:, 0]).max() <= LIMITS.accel * tick_s + TOL
    assert np.abs(steps[:, 1]).max() <= LIMITS.alpha * tick_s + TOL


# --- pure maths ------------------------------------------------------------------------------

def test_rate_limit_and_command_limits():
    assert ctl.rate_limit(1.0, 0.0, 0.5, 0.2) == pytest.approx(0.1)
    assert ctl.rate_limit(-1.0, 0.0, 0.5, 0.2) == pytest.approx(-0.1)
    assert ctl.rate_limit(0.05, 0.0, 0.5, 0.2) == 0.05
    command = ctl.limit_command(ctl.BaseCommand(5.0, -5.0), ctl.BaseCommand(0.95, -1.0), LIMITS, 0.2)
    assert command == ctl.BaseCommand(1.0, -1.05)
    assert ctl.limit_command(ctl.BaseCommand(-1.0, 0.0), ctl.BaseCommand(), LIMITS, 1.0).v == -0.2


def test_path_geometry():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    arcs = ctl.arc_lengths(path)
    np.testing.assert_allclose(arcs, [0.0, 2.0, 3.0])
    segments = ctl.PathSegments.of(path, arcs)
    np.testing.assert_allclose(segments.point_at(2.5), [2.0, 0.5])
    np.testing.assert_allclose(segments.point_at(9.0), [2.0, 1.0])
    assert segments.project(np.array([1.0, 0.3]), 0.0, 3.0) == pytest.approx(1.0)
    # The window keeps the projection from jumping ahead to a nearer later part of the path.
    assert segments.project(np.array([1.9, 0.6]), 0.0, 1.5) == pytest.approx(1.5)
    assert segments.project(np.array([1.9, 0.6]), 0.0, 3.0) == pytest.approx(2.6)


def test_pursuit_curvature_is_the_arc_through_the_point():
    assert ctl.pursuit_curvature(np.array([1.0, 1.0])) == pytest.approx(1.0)  # quarter circle, r = 1
    assert ctl.pursuit_curvature(np.array([1.0, -1.0])) == pytest.approx(-1.0)
    assert ctl.pursuit_curvature(np.array([2.0, 0.0])) == 0.0
    local = ctl.to_robot_frame(np.array([1.0, 1.0, math.pi / 2]), np.array([1.0, 2.0]))
    np.testing.assert_allclose(local, [1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("distance", [0.01, 0.3, 2.0])
def test_stopping_speed_stops_within_the_distance_with_a_tick_of_latency(distance):
    speed = ctl.stopping_speed(distance, 0.5, 0.2)
    travelled = speed * 0.2  # one tick before the brake acts
    while speed > 0:  # then the setpoint ramps down at 0.5 m/s^2 within each tick
        next_speed = max(speed - 0.5 * 0.2, 0.0)
        ramp = (speed - next_speed) / 0.5
        travelled += (speed + next_speed) / 2 * ramp + next_speed * (0.2 - ramp)
        speed = next_speed
    assert travelled == pytest.approx(distance, abs=1e-9)
    assert ctl.rotation_speed(-3.0, LIMITS, 2.0, 0.2) == -LIMITS.omega_max


def test_bad_paths_are_refused():
    with pytest.raises(ValueError, match=r"\[start, goal\]"):
        ctl.PathFollower(np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="N >= 2"):
        ctl.PathFollower(np.array([[0.0, 0.0], [np.nan, 1.0]]))


# --- ticks -----------------------------------------------------------------------------------

def test_tick_ramps_base_and_torso_at_their_limits():
    model, data, robot = room(1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="limit_command"):
        ctl.advance_tick(model, data, robot, ctl.BaseCommand(1.5, 0.0))
    speeds = []
    for _ in range(5):
        ctl.advance_tick(model, data, robot, ctl.BaseCommand(1.0, 0.0), torso=0.35)
        speeds.append(robot.base_velocity(data)[0])
    # The physics follows the ramp: 0.1 m/s more per 0.2 s tick, not a jump to 1 m/s.
    lag = LIMITS.accel * tiago.SERVO_TIME  # a first-order servo trails a ramp by rate x time constant
    np.testing.assert_allclose(speeds, np.array([0.1, 0.2, 0.3, 0.4, 0.5]) - lag, atol=0.002)
    assert robot.torso_ctrl(data) == pytest.approx(5 * 0.2 * tiago.TORSO_SPEED)
    assert robot.posture(data)[0] == pytest.approx(5 * 0.2 * tiago.TORSO_SPEED, abs=0.01)  # servo lag
    assert data.time == pytest.approx(1.0)


def test_tick_must_divide_into_timesteps():
    model, data, robot = room(1.0, 2.0, 0.0, timestep=0.003)
    with pytest.raises(ValueError, match="multiple of the model timestep"):
        ctl.advance_tick(model, data, robot, ctl.BaseCommand())


# --- path following --------------------------------------------------------------------------

@pytest.mark.parametrize("timestep", [0.002, 0.005])
def test_follows_an_l_shaped_path_around_the_obstacle(timestep):
    model, data, robot = room(*L_PATH[0], 0.0, timestep)
    result = ctl.follow_path(model, data, robot, L_PATH, max_ticks=150)
    assert result.status is ctl.FollowStatus.ARRIVED
    assert np.linalg.norm(result.poses[-1, :2] - L_PATH[-1]) < ctl.FollowerConfig().goal_tolerance
    assert distance_to_path(L_PATH, result.poses[:, :2]).max() < 0.1
    assert result.path_length == pytest.approx(ctl.arc_lengths(L_PATH)[-1], rel=0.05)
    assert result.max_penetration == 0.0  # the path is clear: not a single contact
    assert_within_limits(result.commands)
    # The robot itself never goes faster than allowed either (servo overshoot included).
    speeds = np.diff(result.poses[:, :2], axis=0) / ctl.TICK_S
    assert np.linalg.norm(speeds, axis=1).max() <= 0.5 + 0.01  # default cruise speed
    # It starts facing +x with the path going +y: it turns in place first.
    assert result.statuses[0] is ctl.FollowStatus.ROTATING and result.commands[0, 0] == 0.0


def test_follows_random_polylines_and_grid_staircases():
    model, data, robot = room(0.0, 0.0, 0.0, boxes=())
    rng = np.random.default_rng(11)
    for trial in range(10):
        mujoco.mj_resetData(model, data)
        robot.set_base_pose(data, 0.0, 0.0, rng.uniform(-math.pi, math.pi))
        corners = np.cumsum(np.vstack([[0.0, 0.0], rng.uniform(-3.0, 3.0, (rng.integers(2, 5), 2))]), axis=0)
        path = corners
        if trial % 2:  # the 5 cm cells a grid planner returns, unsmoothed
            arcs = ctl.arc_lengths(corners)
            dense = np.array([ctl.PathSegments.of(corners, arcs).point_at(s) for s in np.arange(0.0, arcs[-1], 0.05)])
            path = np.vstack([np.round(dense / 0.05) * 0.05, corners[-1]])
        result = ctl.follow_path(model, data, robot, path, max_ticks=400)
        assert result.status is ctl.FollowStatus.ARRIVED, f"trial {trial}"
        assert distance_to_path(path, result.poses[:, :2]).max() < 0.2
        assert_within_limits(result.commands)


def test_goal_behind_turns_in_place_then_drives():
    model, data, robot = room(3.0, 3.2, 0.0)
    path = np.array([[3.0, 3.2], [1.0, 3.2]])
    result = ctl.follow_path(model, data, robot, path, max_ticks=100)
    assert result.status is ctl.FollowStatus.ARRIVED
    rotating = [s is ctl.FollowStatus.ROTATING for s in result.statuses]
    turn_ticks = rotating.index(False)
    assert turn_ticks > 5
    assert np.abs(result.poses[:turn_ticks + 1, :2] - path[0]).max() < 0.01
    assert_within_limits(result.commands)


def test_out_of_budget_ends_on_time():
    model, data, robot = room(*L_PATH[0], 0.0)
    result = ctl.follow_path(model, data, robot, L_PATH, max_ticks=20)
    assert result.status is ctl.FollowStatus.OUT_OF_BUDGET and result.ticks == 20


def test_stuck_against_a_wall_backs_off_and_asks_for_a_replan():
    model, data, robot = room(1.0, 3.0, 0.0)
    through_wall = np.array([[1.0, 3.0], [8.0, 3.0]])
    result = ctl.follow_path(model, data, robot, through_wall, max_ticks=200)
    assert result.status is ctl.FollowStatus.NEEDS_REPLAN and result.ticks < 100
    closest = result.poses[:, 0].max()
    assert closest == pytest.approx(6.0 - tiago.BASE_RADIUS, abs=0.01)  # pressed on the wall ...
    assert result.max_penetration < 0.01  # ... without going into it
    assert ctl.FollowStatus.RECOVERING in result.statuses
    assert closest - result.poses[-1, 0] >= ctl.FollowerConfig().backoff_distance - 0.01  # backed off
    assert_within_limits(result.commands)


def test_replan_callback_gets_the_robot_home():
    model, data, robot = room(1.0, 3.0, 0.0)
    asked_from = []

    def replan(pose):
        asked_from.append(pose)
        return np.array([pose[:2], [4.0, 3.0]])

    result = ctl.follow_path(model, data, robot, np.array([[1.0, 3.0], [8.0, 3.0]]), max_ticks=300,
                             replan=replan)
    assert result.status is ctl.FollowStatus.ARRIVED and result.replans == 1
    assert asked_from[0][0] < 6.0 - tiago.BASE_RADIUS - 0.1
    assert np.linalg.norm(result.poses[-1, :2] - [4.0, 3.0]) < 0.1


# --- scan ------------------------------------------------------------------------------------

def run_scan(config: ctl.ScanConfig):
    model, data, robot = room(4.5, 1.0, 0.4, timestep=0.005)
    scan = ctl.Scan(robot.base_pose(data)[2], config=config)
    views = []
    while (step := scan.next(robot.base_pose(data))) is not None:
        base, head = step
        ctl.advance_tick(model, data, robot, base, head)
        views.append((head, robot.posture(data), robot.base_pose(data), robot.camera_forward(data)))
        assert len(views) < 100
    return views


def test_scan_sweeps_the_head_and_turns_around():
    views = run_scan(ctl.ScanConfig())
    pans = {round(head.pan, 3) for head, *_ in views}
    assert min(pans) == pytest.approx(tiago.HEAD_PAN_RANGE[0], abs=1e-3)
    assert max(pans) == pytest.approx(tiago.HEAD_PAN_RANGE[1], abs=1e-3)
    assert {head.tilt for head, *_ in views} == {0.0, -0.7}
    for head, posture, pose, _ in views:
        # Each view is taken with the head settled on its setpoint and the base in place.
        if abs(pose[2] - 0.4) < 1e-3 or abs(ctl.wrap_angle(pose[2] - 0.4 - math.pi)) < 0.06:
            assert np.abs(posture[1:] - [head.pan, head.tilt]).max() < math.radians(2)
        np.testing.assert_allclose(pose[:2], [4.5, 1.0], atol=0.005)
    # The camera looked all around: every bearing is within half a field of view of some view.
    bearings = np.array([math.atan2(f[1], f[0]) for *_, f in views])
    half_fov = math.radians(tiago.CAMERA_HFOV_DEG) / 2
    gaps = [np.abs([ctl.wrap_angle(b - a) for b in bearings]).min()
            for a in np.linspace(-math.pi, math.pi, 361)]
    assert max(gaps) < half_fov
    assert views[-1][0] == ctl.HeadTarget() and len(views) < 45


def test_scan_without_turning_keeps_the_base_still():
    views = run_scan(ctl.ScanConfig(turn_around=False, tilts=(-0.5,)))
    assert len(views) == len(ctl.pan_stops(0.2)) + 1
    assert max(abs(pose[2] - 0.4) for _, _, pose, _ in views) < 1e-3  # the head's reaction only
    with pytest.raises(ValueError, match="head tilt"):
        ctl.Scan(0.0, config=ctl.ScanConfig(tilts=(-2.0,)))
