"""The contact guard: substeps that skip collision detection compute what full substeps compute."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from robots import tiago
from robots.stepping import TICK_S, BaseCommand, HeadTarget, advance_tick, limit_command
from tests.robots.test_stepping import room

STATE = ("qpos", "qvel", "act", "qacc", "qacc_warmstart", "ctrl", "time")


def test_posture_bounds_hold_in_random_postures():
    """Every corner of every collision geom's box stays within the bounds, off the sampling grid too."""
    bounds = tiago.posture_bounds()
    model = tiago.robot_spec().compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    joints = [model.joint(j) for j in ("torso_lift", "head_pan", "head_tilt")]
    assert bounds["base_shell"] == pytest.approx(
        (0.27, 0.02, 0.3), abs=1e-12
    )  # an upright cylinder: its radius and its two faces
    for _ in range(300):
        for joint in joints:
            data.qpos[joint.qposadr[0]] = rng.uniform(*model.jnt_range[joint.id])
        mujoco.mj_kinematics(model, data)
        for name, (reach, low, high) in bounds.items():
            g = model.geom(name).id
            rot = data.geom_xmat[g].reshape(3, 3)
            local = model.geom_aabb[g, :3] + corners * model.geom_aabb[g, 3:]
            points = data.geom_xpos[g] + local @ rot.T
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:  # upright on the base
                assert abs(rot[2, 2]) == 1.0
                assert np.linalg.norm(data.geom_xpos[g, :2]) + model.geom_size[g, 0] <= reach
            else:
                assert np.linalg.norm(points[:, :2], axis=1).max() <= reach
            assert low <= points[:, 2].min() and points[:, 2].max() <= high


def _drive(model, data, robot, commands):
    states = []
    for v, omega, pan, tilt, lift in commands:
        advance_tick(model, data, robot, BaseCommand(v, omega), HeadTarget(pan, tilt), lift)
        states.append(b"".join(np.asarray(getattr(data, f)).tobytes() for f in STATE))
    return states


def test_guarded_ticks_equal_full_ticks_bit_for_bit():
    """Random commands in the test room, into the walls and the box as well: every tick's state is the
    one of ticks that run collision detection on every substep."""
    model, data, robot = room(1.5, 2.8, 0.0, timestep=0.005)
    assert robot.contact_guard is not None
    rng = np.random.default_rng(1)
    commands, v, omega = [], 0.0, 0.0
    for _ in range(400):
        target = BaseCommand(rng.uniform(-0.2, 1.0), rng.uniform(-1.05, 1.05))
        limited = limit_command(target, BaseCommand(v, omega), tiago.PMB2_LIMITS, TICK_S)
        v, omega = limited.v, limited.omega
        commands.append((v, omega, rng.uniform(-1.3, 1.3), rng.uniform(-1.0, 0.78), rng.uniform(0.0, 0.35)))
    guarded = _drive(model, data, robot, commands)
    model2, data2, robot2 = room(1.5, 2.8, 0.0, timestep=0.005)
    full = _drive(model2, data2, dataclasses.replace(robot2, contact_guard=None), commands)
    assert guarded == full
    # the run did both: ticks that skipped collision detection and ticks with contacts
    model3, data3, robot3 = room(1.5, 2.8, 0.0, timestep=0.005)
    contacts, skipped = 0, 0
    for v, omega, pan, tilt, lift in commands:
        skipped += robot3.contact_guard.free_substeps(data3, model3.opt.timestep, 40)
        advance_tick(model3, data3, robot3, BaseCommand(v, omega), HeadTarget(pan, tilt), lift)
        contacts += data3.ncon > 0
    assert skipped > 0 and contacts > 0


def test_free_substeps_shrink_near_obstacles():
    model, data, robot = room(1.0, 3.0, 0.0, timestep=0.005)  # 1 m from the nearest walls
    guard, dt = robot.contact_guard, model.opt.timestep
    assert guard.free_substeps(data, dt, 40) == 40  # 0.2 s at 1.25 m/s is 0.25 m
    data.qvel[robot.dof[0]] = 2.0  # faster than the drive's setpoints: the bound follows the speed
    assert guard.free_substeps(data, dt, 200) == int((1.0 - 0.27 - 0.02) / (2.25 * dt))
    # the box's face at x = 1.9: the base shell (0.27 m) 3 cm away leaves 1 cm beyond the margin
    robot.set_base_pose(data, 1.9 - 0.27 - 0.03, 1.6, 0.0)
    assert guard.free_substeps(data, dt, 40) == int(0.01 / (1.25 * dt))
    # standing, with no forward setpoint this tick: the slack alone bounds the speed
    assert guard.free_substeps(data, dt, 40, setpoint=0.0) == int(0.01 / (0.25 * dt))
    robot.set_base_pose(data, 1.9 - 0.27 - 0.01, 1.6, 0.0)
    assert guard.free_substeps(data, dt, 40) == 0


def test_no_guard_when_something_collidable_moves():
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1])
    spec.worldbody.add_body(name="cart", pos=[3, 0, 0.3], mocap=True).add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.2, 0.2]
    )
    names = tiago.attach_robot(spec, 0.0, 0.0, 0.0)
    model = spec.compile()
    assert names.bind(model).contact_guard is None
    spec.body("cart").first_geom().contype, spec.body("cart").first_geom().conaffinity = 0, 0
    assert names.bind(spec.compile()).contact_guard is not None  # a mocap body the robot passes through
    raised = mujoco.MjSpec()
    raised.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], pos=[0, 0, 0.05])
    names = tiago.attach_robot(raised, 0.0, 0.0, 0.0)
    assert names.bind(raised.compile()).contact_guard is None  # a floor above the base's bottom
    assert math.isclose(tiago.posture_bounds()["base_shell"][1], 0.02)
