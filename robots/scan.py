"""The scan at a goal: the head sweeps its pan range row by row of tilts, the base turns around
and the sweep runs back, then the head returns to level and forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robots.follower import rotation_speed, wrap_angle
from robots.stepping import TICK_S, BaseCommand, HeadTarget, limit_command
from robots.tiago import CAMERA_HFOV_DEG, HEAD_PAN_RANGE, PMB2_LIMITS, BaseLimits, check_posture


@dataclass(frozen=True)
class ScanConfig:
    tilts: tuple[float, ...] = (0.0, -0.7)  # level, then down onto table tops
    overlap: float = 0.2  # share of the horizontal field of view seen by two neighbouring pan stops
    turn_around: bool = True  # turn the base by pi and sweep again, to see all around
    turn_tolerance: float = 0.05
    rotate_gain: float = 2.0
    tick_s: float = TICK_S


def pan_stops(overlap: float) -> np.ndarray:
    """Evenly spaced pan angles over the head's range, neighbours at most (1 - overlap) fov apart."""
    low, high = HEAD_PAN_RANGE
    spacing = (1.0 - overlap) * math.radians(CAMERA_HFOV_DEG)
    return np.linspace(low, high, math.ceil((high - low) / spacing) + 1)


def head_sweep(config: ScanConfig) -> list[HeadTarget]:
    """Head setpoints, one per tick: each tilt row pans across, alternating direction."""
    stops = pan_stops(config.overlap)
    return [
        HeadTarget(float(pan), tilt)
        for row, tilt in enumerate(config.tilts)
        for pan in (stops if row % 2 == 0 else stops[::-1])
    ]


class Scan:
    """Looking around at a goal, one tick at a time: `next(pose)` gives the base command and head
    setpoint for the next tick, or None when done. A head sweep, then (with turn_around) a turn in
    place by pi and the sweep backwards, then the head back to level and forward."""

    def __init__(
        self,
        start_yaw: float,
        limits: BaseLimits = PMB2_LIMITS,
        config: ScanConfig = ScanConfig(),
        command: BaseCommand = BaseCommand(),
    ):
        self.limits = limits
        self.config = config
        self.command = command
        if not config.tilts:
            raise ValueError("ScanConfig.tilts is empty; give at least one head tilt, e.g. (0.0,)")
        for tilt in config.tilts:
            check_posture(tilt=tilt)
        sweep = head_sweep(config)
        # The backward sweep starts at the stop the turn was made at, which the last turn tick saw.
        self._first, self._second = list(sweep), list(reversed(sweep))[1:] if config.turn_around else []
        self._turn_target = wrap_angle(start_yaw + math.pi) if config.turn_around else None
        self._head = sweep[0]

    def next(self, pose: np.ndarray) -> tuple[BaseCommand, HeadTarget] | None:
        desired = BaseCommand()
        if self._first:
            self._head = self._first.pop(0)
        elif self._turn_target is not None:
            error = wrap_angle(self._turn_target - float(pose[2]))
            if abs(error) > self.config.turn_tolerance:
                omega = rotation_speed(error, self.limits, self.config.rotate_gain, self.config.tick_s)
                desired = BaseCommand(0.0, omega)
            elif self.command == BaseCommand():
                self._turn_target = None
                self._head = self._second.pop(0)
        elif self._second:
            self._head = self._second.pop(0)
        elif self._head != HeadTarget():
            self._head = HeadTarget()
        elif self.command == BaseCommand():
            return None
        self.command = limit_command(desired, self.command, self.limits, self.config.tick_s)
        return self.command, self._head
