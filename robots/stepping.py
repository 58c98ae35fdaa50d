"""Control ticks: the base and head commands, the limits a command keeps, and one tick of physics.

One environment step is one control tick: `advance_tick` applies one command for `tick_s` (0.2 s)
of simulated time, ramping the base servos' setpoints substep by substep so that the PMB2
accelerations hold in the physics too, not only between ticks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco

from robots.tiago import PMB2_LIMITS, TORSO_SPEED, BaseLimits, Robot, check_posture

TICK_S = 0.2


@dataclass(frozen=True)
class BaseCommand:
    """Forward speed v (m/s) and yaw rate omega (rad/s) in the robot frame."""

    v: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True)
class HeadTarget:
    """Head pan and tilt setpoints (rad; pan positive left, tilt positive up)."""

    pan: float = 0.0
    tilt: float = 0.0


# ---------------------------------------------------------------------------------------------
# Pure maths


def rate_limit(target: float, current: float, max_rate: float, dt: float) -> float:
    """Move `current` towards `target` by at most max_rate * dt (landing exactly on it)."""
    step = max_rate * dt
    if abs(target - current) <= step:
        return target
    return current + math.copysign(step, target - current)


def limit_command(desired: BaseCommand, previous: BaseCommand, limits: BaseLimits, dt: float) -> BaseCommand:
    """Clip to the speed ranges, then rate-limit both speeds against the previous command."""
    v = min(max(desired.v, limits.v_min), limits.v_max)
    omega = min(max(desired.omega, -limits.omega_max), limits.omega_max)
    return BaseCommand(rate_limit(v, previous.v, limits.accel, dt), rate_limit(omega, previous.omega, limits.alpha, dt))


# ---------------------------------------------------------------------------------------------
# Physics stepping


def substeps(model: mujoco.MjModel, tick_s: float = TICK_S) -> int:
    """Number of mj_step calls in one control tick."""
    n = round(tick_s / model.opt.timestep)
    if n < 1 or abs(n * model.opt.timestep - tick_s) > 1e-9:
        raise ValueError(
            f"tick_s={tick_s} is not a multiple of the model timestep {model.opt.timestep}; "
            "choose a timestep that divides the tick (e.g. 0.002 or 0.005 s)"
        )
    return n


def advance_tick(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    robot: Robot,
    base: BaseCommand,
    head: HeadTarget | None = None,
    torso: float | None = None,
    *,
    limits: BaseLimits = PMB2_LIMITS,
    tick_s: float = TICK_S,
) -> None:
    """Simulate one control tick: base setpoints ramp towards `base` at the acceleration limits,
    the torso setpoint slews at TORSO_SPEED towards `torso`, the head servos get `head`
    (None keeps the current setpoint)."""
    if limit_command(base, base, limits, tick_s) != base:
        raise ValueError(f"{base} is outside the base limits {limits}; pass it through limit_command")
    if head is not None:
        check_posture(pan=head.pan, tilt=head.tilt)
        robot.set_head_ctrl(data, head.pan, head.tilt)
    check_posture(torso=torso)
    torso_target = robot.torso_ctrl(data) if torso is None else torso
    dt = model.opt.timestep
    n = substeps(model, tick_s)
    # The setpoints evolve by the rate limits alone (mj_step leaves data.ctrl as it is), so they are
    # carried as floats between the substeps instead of read back from data.ctrl each time.
    ctrl, (i_v, i_omega), i_lift = data.ctrl, robot.base_actuators, robot.torso_actuator
    v, omega = robot.base_ctrl(data)
    lift = robot.torso_ctrl(data)
    # The first `free` substeps cannot touch anything: they skip collision detection (same values).
    # The drive's setpoint ramps from v to base.v: no larger than either over the tick.
    free = (
        0 if robot.contact_guard is None else robot.contact_guard.free_substeps(data, dt, n, max(abs(v), abs(base.v)))
    )
    option = model.opt
    flags = option.disableflags
    if free:
        option.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        for done in range(n):
            if done == free and free:
                option.disableflags = flags
            if v == base.v and omega == base.omega and lift == torso_target:  # step the rest at once
                skipping = max(free - done, 0)
                if skipping:
                    mujoco.mj_step(model, data, nstep=skipping)
                    option.disableflags = flags
                if n - done - skipping:
                    mujoco.mj_step(model, data, nstep=n - done - skipping)
                return
            v = rate_limit(base.v, v, limits.accel, dt)
            omega = rate_limit(base.omega, omega, limits.alpha, dt)
            lift = rate_limit(torso_target, lift, TORSO_SPEED, dt)
            ctrl[i_v], ctrl[i_omega], ctrl[i_lift] = v, omega, lift
            mujoco.mj_step(model, data)
    finally:
        option.disableflags = flags


Tick = Callable[[BaseCommand, HeadTarget | None], None]  # one control tick under a base command and head setpoint


def ticker(
    model: mujoco.MjModel, data: mujoco.MjData, robot: Robot, limits: BaseLimits = PMB2_LIMITS, tick_s: float = TICK_S
) -> Tick:
    """The default `tick` of the behaviours: `advance_tick` on this model and data. An environment
    passes its own step instead, so that a scripted agent acts only through it."""
    return lambda base, head=None: advance_tick(model, data, robot, base, head, limits=limits, tick_s=tick_s)
