"""The robot model: facts, attachment, stability, unicycle motion, real contacts."""

import math

import mujoco
import numpy as np
import pytest

from robots import tiago

WALL_X = 2.0  # inner face of the test wall


def wall_world(timestep: float = 0.002) -> mujoco.MjSpec:
    """Floor, one wall box whose face is at x = WALL_X, a shadowless light."""
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.worldbody.add_light(pos=[0, 0, 3], castshadow=False)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1])
    spec.worldbody.add_geom(
        name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 3.0, 1.0], pos=[WALL_X + 0.05, 0, 1.0]
    )
    return spec


def compiled(spec: mujoco.MjSpec, names: tiago.RobotNames):
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data, names.bind(model)


def test_model_matches_the_tiago_facts():
    model = tiago.robot_spec().compile()
    hfov = 2 * math.atan(math.tan(math.radians(model.cam_fovy[0]) / 2) * tiago.CAMERA_ASPECT)
    assert math.degrees(hfov) == pytest.approx(63.0, abs=0.01)
    assert 28.0 <= model.body_subtreemass[model.body("base").id] <= 47.0
    assert model.geom("base_shell").size[0] == pytest.approx(0.27)
    np.testing.assert_allclose(model.joint("torso_lift").range, [0.0, 0.35])
    np.testing.assert_allclose(model.joint("head_pan").range, np.radians([-75, 75]), atol=1e-3)
    np.testing.assert_allclose(model.joint("head_tilt").range, np.radians([-60, 45]), atol=1e-3)
    np.testing.assert_allclose(model.actuator("drive").ctrlrange, [-0.2, 1.0])
    np.testing.assert_allclose(model.actuator("turn").ctrlrange, [-1.05, 1.05])
    data = mujoco.MjData(model)  # the robot alone drives a circle without blowing up
    data.ctrl[:2] = 1.0, 1.0
    mujoco.mj_step(model, data, nstep=2500)
    assert np.isfinite(data.qpos).all() and not data.warning.number.any()
    yaw = data.qpos[2]
    forward, lateral = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]]) @ data.qvel[:2]
    assert [forward, lateral, data.qvel[2]] == pytest.approx([1.0, 0.0, 1.0], abs=0.01)


@pytest.mark.parametrize("lift, height", [(0.0, 1.07), (0.35, 1.42)])
def test_head_camera_height_and_level_view(lift, height):
    spec = wall_world()
    model, data, robot = compiled(spec, tiago.attach_robot(spec, 0.0, 0.0, 0.0))
    robot.set_posture(data, lift, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    assert robot.camera_position(data)[2] == pytest.approx(height, abs=0.005)
    np.testing.assert_allclose(robot.camera_forward(data), [1.0, 0.0, 0.0], atol=1e-9)
    # Tilt is positive up, pan positive left.
    robot.set_posture(data, lift, 0.5, 0.4)
    mujoco.mj_forward(model, data)
    forward = robot.camera_forward(data)
    assert forward[2] == pytest.approx(math.sin(0.4), abs=1e-6) and forward[1] > 0


@pytest.mark.parametrize("x, y, yaw", [(1.0, -0.5, 0.0), (-2.0, 3.0, 2.5), (0.3, 0.2, -1.9)])
def test_attached_base_reads_world_pose_and_drives_along_its_heading(x, y, yaw):
    spec = wall_world()
    names = tiago.attach_robot(spec, x, y, yaw)
    model, data, robot = compiled(spec, names)
    np.testing.assert_allclose(robot.base_pose(data), [x, y, yaw], atol=1e-12)
    np.testing.assert_allclose(data.xpos[robot.base_body][:2], [x, y], atol=1e-12)
    forward = robot.camera_forward(data)
    assert math.atan2(forward[1], forward[0]) == pytest.approx(yaw, abs=1e-9)
    named = [model.geom(int(g)).name for g in robot.geoms if model.geom(int(g)).name]
    assert len(named) == 4 and all(name.startswith(names.prefix) for name in named)
    robot.set_base_ctrl(data, 0.3, 0.0)
    mujoco.mj_step(model, data, nstep=500)  # 1 s
    moved = robot.base_pose(data)[:2] - [x, y]
    assert 0.28 < np.linalg.norm(moved) <= 0.3  # 1 s at 0.3 m/s, less the servo's lag
    assert robot.base_velocity(data) == pytest.approx([0.3, 0.0, 0.0], abs=1e-4)
    assert math.atan2(moved[1], moved[0]) == pytest.approx(yaw, abs=1e-3)
    mujoco.mj_resetData(model, data)  # reset goes back to the start pose
    np.testing.assert_allclose(robot.base_pose(data), [x, y, yaw], atol=1e-12)


def test_a_second_robot_needs_its_own_prefix():
    spec = wall_world()
    tiago.attach_robot(spec, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="another prefix"):
        tiago.attach_robot(spec, 1.0, 0.0, 0.0)
    other = tiago.attach_robot(spec, -1.0, 1.0, 0.0, prefix="helper/")
    model = spec.compile()
    assert other.bind(model).base_body != tiago.RobotNames("robot/").bind(model).base_body
    with pytest.raises(KeyError, match="attach_robot"):
        tiago.RobotNames("nobody/").bind(model)


def test_posture_out_of_range_is_refused():
    spec = wall_world()
    _, data, robot = compiled(spec, tiago.attach_robot(spec, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="head tilt"):
        robot.set_posture(data, 0.1, 0.0, -1.5)


@pytest.mark.parametrize("timestep", [0.002, 0.005])
def test_standing_still_for_ten_seconds_is_stable(timestep):
    spec = wall_world(timestep)
    model, data, robot = compiled(spec, tiago.attach_robot(spec, 0.5, -0.5, 0.7))
    posture = np.array([0.15, 0.6, -0.5])
    robot.set_posture(data, *posture)
    mujoco.mj_step(model, data, nstep=round(10.0 / timestep))
    assert np.isfinite(data.qpos).all() and not data.warning.number.any()
    np.testing.assert_allclose(robot.base_pose(data), [0.5, -0.5, 0.7], atol=1e-9)
    np.testing.assert_allclose(robot.posture(data), posture, atol=1e-3)
    assert np.abs(data.qvel).max() < 1e-6


def test_base_cannot_move_sideways():
    spec = wall_world()
    model, data, robot = compiled(spec, tiago.attach_robot(spec, -3.0, 0.0, 0.0))
    rng = np.random.default_rng(3)
    lateral = []
    for v, omega in zip(rng.uniform(0.0, 1.0, 10), rng.uniform(-1.05, 1.05, 10)):
        robot.set_base_ctrl(data, v, omega)
        for _ in range(250):
            mujoco.mj_step(model, data)
            lateral.append(robot.base_velocity(data)[1])
    assert np.abs(lateral).max() < 2e-3  # only the tyres' compliance under centripetal load
    # A 150 N shove: sideways the base holds, forwards the drive servo yields.
    robot.set_base_ctrl(data, 0.0, 0.0)
    mujoco.mj_step(model, data, nstep=1000)
    for direction, expect_moved in ((np.array([0.0, 1.0]), False), (np.array([1.0, 0.0]), True)):
        yaw = robot.base_pose(data)[2]
        rotation = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        start = robot.base_pose(data)[:2]
        data.xfrc_applied[robot.base_body, :2] = 150.0 * rotation @ direction
        mujoco.mj_step(model, data, nstep=500)
        data.xfrc_applied[robot.base_body] = 0.0
        shift = np.linalg.norm(robot.base_pose(data)[:2] - start)
        assert (shift > 0.05) if expect_moved else (shift < 2e-3)


@pytest.mark.parametrize("yaw", [0.0, 0.6])
def test_driving_into_a_wall_stops_without_penetration(yaw):
    spec = wall_world()
    model, data, robot = compiled(spec, tiago.attach_robot(spec, 0.0, 0.0, yaw))
    robot.set_base_ctrl(data, 1.0, 0.0)
    deepest, nearest = 0.0, math.inf
    for _ in range(2000):  # 4 s: the wall is reached after about 2 s
        mujoco.mj_step(model, data)
        deepest = max(deepest, robot.max_penetration(data))
        nearest = min(nearest, WALL_X - robot.base_pose(data)[0])
    assert deepest < 0.01
    assert nearest > tiago.BASE_RADIUS - 0.01
    assert WALL_X - robot.base_pose(data)[0] == pytest.approx(tiago.BASE_RADIUS, abs=0.01)  # it got there
