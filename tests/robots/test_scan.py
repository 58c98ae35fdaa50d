"""The scan at a goal."""

import math

import numpy as np
import pytest

from robots import tiago
from robots.follower import wrap_angle
from robots.scan import Scan, ScanConfig, pan_stops
from robots.stepping import HeadTarget, advance_tick
from tests.robots.test_stepping import room


def run_scan(config: ScanConfig):
    model, data, robot = room(4.5, 1.0, 0.4, timestep=0.005)
    scan = Scan(robot.base_pose(data)[2], config=config)
    views = []
    while (step := scan.next(robot.base_pose(data))) is not None:
        base, head = step
        advance_tick(model, data, robot, base, head)
        views.append((head, robot.posture(data), robot.base_pose(data), robot.camera_forward(data)))
        assert len(views) < 100
    return views


def test_scan_sweeps_the_head_and_turns_around():
    views = run_scan(ScanConfig())
    pans = {round(head.pan, 3) for head, *_ in views}
    assert min(pans) == pytest.approx(tiago.HEAD_PAN_RANGE[0], abs=1e-3)
    assert max(pans) == pytest.approx(tiago.HEAD_PAN_RANGE[1], abs=1e-3)
    assert {head.tilt for head, *_ in views} == {0.0, -0.7}
    for head, posture, pose, _ in views:
        # Each view is taken with the head settled on its setpoint and the base in place.
        if abs(pose[2] - 0.4) < 1e-3 or abs(wrap_angle(pose[2] - 0.4 - math.pi)) < 0.06:
            assert np.abs(posture[1:] - [head.pan, head.tilt]).max() < math.radians(2)
        np.testing.assert_allclose(pose[:2], [4.5, 1.0], atol=0.005)
    # The camera looked all around: every bearing is within half a field of view of some view.
    bearings = np.array([math.atan2(f[1], f[0]) for *_, f in views])
    half_fov = math.radians(tiago.CAMERA_HFOV_DEG) / 2
    gaps = [np.abs([wrap_angle(b - a) for b in bearings]).min() for a in np.linspace(-math.pi, math.pi, 361)]
    assert max(gaps) < half_fov
    assert views[-1][0] == HeadTarget() and len(views) < 45


def test_scan_without_turning_keeps_the_base_still():
    views = run_scan(ScanConfig(turn_around=False, tilts=(-0.5,)))
    assert len(views) == len(pan_stops(0.2)) + 1
    assert max(abs(pose[2] - 0.4) for _, _, pose, _ in views) < 1e-3  # the head's reaction only
    with pytest.raises(ValueError, match="head tilt"):
        Scan(0.0, config=ScanConfig(tilts=(-2.0,)))
