"""Control ticks: command limits, ticks under the PMB2 limits."""

import mujoco
import numpy as np
import pytest

from robots import tiago
from robots.stepping import BaseCommand, advance_tick, limit_command, rate_limit

LIMITS = tiago.PMB2_LIMITS
# A 6 m x 4 m room (inner faces x = 0..6, y = 0..4) with a 1.2 m x 0.8 m box in the way.
WALLS = [
    ([3.0, -0.05], [3.1, 0.05]),
    ([3.0, 4.05], [3.1, 0.05]),
    ([-0.05, 2.0], [0.05, 2.0]),
    ([6.05, 2.0], [0.05, 2.0]),
]
OBSTACLE = ([2.5, 1.6], [0.6, 0.4])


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


# --- pure maths ------------------------------------------------------------------------------


def test_rate_limit_and_command_limits():
    assert rate_limit(1.0, 0.0, 0.5, 0.2) == pytest.approx(0.1)
    assert rate_limit(-1.0, 0.0, 0.5, 0.2) == pytest.approx(-0.1)
    assert rate_limit(0.05, 0.0, 0.5, 0.2) == 0.05
    command = limit_command(BaseCommand(5.0, -5.0), BaseCommand(0.95, -1.0), LIMITS, 0.2)
    assert command == BaseCommand(1.0, -1.05)
    assert limit_command(BaseCommand(-1.0, 0.0), BaseCommand(), LIMITS, 1.0).v == -0.2


# --- ticks -----------------------------------------------------------------------------------


def test_tick_ramps_base_and_torso_at_their_limits():
    model, data, robot = room(1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="limit_command"):
        advance_tick(model, data, robot, BaseCommand(1.5, 0.0))
    speeds = []
    for _ in range(5):
        advance_tick(model, data, robot, BaseCommand(1.0, 0.0), torso=0.35)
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
        advance_tick(model, data, robot, BaseCommand())
