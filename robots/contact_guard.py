"""Physics substeps that need no collision detection.

While nothing the robot can touch is within its reach, MuJoCo's collision pass finds no contact, and
a step with it switched off (`mjDSBL_CONTACT`) computes every value as the step with it does: the
constraint solver sees no contact either way (tests/robots/test_contact_guard.py compares the state
bit for bit). The pass costs about half of a contact-free step in a furnished home, because it boxes
every collidable geom each step whether anything is near or not (8.5 of 17.7 us on habit 2's 10-room
minival home, AMD EPYC), so a control tick steps the substeps that provably find no contact without it.

The bound, per control tick:
- the robot's collision geoms lie, in any posture (torso lift, head pan and tilt anywhere in their
  ranges), within `reach[g]` of the base's vertical axis and between heights `low[g]` and `high[g]`
  (`robots.tiago.posture_bounds`; the base has no vertical joint, so heights do not depend on where
  it stands);
- every other collidable geom the robot can touch is static (on a body welded to the world) and is
  boxed by its own bounding box, axis-aligned in the world; a box whose heights meet no robot geom's
  (the floors, 2 cm under the base) is dropped, and each other one needs the largest reach among the
  robot geoms whose heights meet its;
- the base axis moves at most `speed * t` in t seconds, with speed = max(the base's speed now, the
  largest drive setpoint of the tick) + SPEED_SLACK: the force-limited velocity servo only pulls the
  speed towards the setpoint, which ramps from its value now to the tick's command, and nothing else
  pushes the base while it touches nothing. The slack covers the torso's and head's reactions on the
  base and the lateral grip: over 3000 ticks of random commands with the head and torso swinging, and
  over 20 FlowMaps episodes, the speed exceeded max(speed at the tick's start, setpoints) by at most
  0.013 m/s at any substep.
Substep k of a tick (its collision pass sees the state after k substeps) then finds no contact while
every box's horizontal distance from the axis exceeds its need plus speed * k * dt + MARGIN.
A world with anything else the robot could touch (a collidable mocap or jointed body, a plane that is
not a floor under the robot) gets no guard: every substep runs collision detection. The boxes are
taken when the robot is bound (`RobotNames.bind`): a model whose static geoms are moved or resized
afterwards needs binding again. MuJoCo's rules for contacts and the flag: docs/reference/mujoco.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import mujoco
import numpy as np

SPEED_SLACK = 0.25  # m/s over the bound speed of the base
MARGIN = 0.02  # m of clearance kept on top of the bound
_PLANE = mujoco.mjtGeom.mjGEOM_PLANE


_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def box_corners(model: mujoco.MjModel, geoms: np.ndarray, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """The 8 world corners [..., G, 8, 3] of geoms' own bounding boxes (`geom_aabb`, in the geom's
    frame) at world poses xpos [..., G, 3] and xmat [..., G, 9] (any leading batch axes)."""
    rot = xmat.reshape(*xmat.shape[:-1], 3, 3)
    local = model.geom_aabb[geoms, None, :3] + _CORNERS * model.geom_aabb[geoms, None, 3:]  # [G, 8, 3]
    return xpos[..., None, :] + np.einsum("...gij,gkj->...gki", rot, local)


def geom_boxes(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-axis-aligned boxes (low [G, 3], high [G, 3]) around geoms at the poses in `data` (after
    kinematics): the extremes of `box_corners`."""
    corners = box_corners(model, geoms, data.geom_xpos[geoms], data.geom_xmat[geoms])
    return corners.min(axis=-2), corners.max(axis=-2)


@dataclass(frozen=True, eq=False)
class ContactGuard:
    """How many of a tick's next physics substeps can find no contact (see the module docstring)."""

    centre: np.ndarray  # [B, 2] horizontal centres and half sizes of the static boxes the robot could reach
    half: np.ndarray
    need: np.ndarray  # [B] the reach of the robot geoms whose heights meet each box's
    x_adr: int  # qpos / qvel addresses of the base's x and y joints
    y_adr: int
    vx_adr: int
    vy_adr: int
    drive_max: float  # m/s, the drive's largest setpoint magnitude
    _last: list = field(default_factory=lambda: [0.0, 0.0, -math.inf], repr=False)  # x, y, room of the last box test

    @staticmethod
    def build(
        model: mujoco.MjModel,
        robot_geoms: np.ndarray,
        reach: np.ndarray,
        low: np.ndarray,
        high: np.ndarray,
        base_qpos: np.ndarray,
        base_dof: np.ndarray,
        drive: int,
    ) -> ContactGuard | None:
        """The guard of one robot in a compiled model: its collision geoms `robot_geoms` with their
        posture bounds (`reach`, `low`, `high`, one each), the base's x and y joints' qpos and dof
        addresses and its drive actuator. None when something the robot could touch can move."""
        own = np.zeros(model.ngeom, dtype=bool)
        own[robot_geoms] = True
        touches = np.zeros(model.ngeom, dtype=bool)
        for g in robot_geoms:
            touches |= (
                (model.geom_contype & model.geom_conaffinity[g]) | (model.geom_contype[g] & model.geom_conaffinity)
            ) > 0
        others = np.flatnonzero(touches & ~own)
        body = model.geom_bodyid[others]
        if ((model.body_weldid[body] != 0) | (model.body_mocapid[body] >= 0)).any():
            return None  # something collidable moves
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        planes = others[model.geom_type[others] == _PLANE]
        for p in planes:
            normal = data.geom_xmat[p].reshape(3, 3)[:, 2]
            if not (normal[2] > 1 - 1e-12 and data.geom_xpos[p, 2] < low.min()):
                return None  # a plane the robot's geoms could reach
        boxes = others[model.geom_type[others] != _PLANE]
        box_low, box_high = geom_boxes(model, data, boxes)
        meets = (box_low[:, None, 2] < high[None, :]) & (box_high[:, None, 2] > low[None, :])  # [B, robot geoms]
        need = np.where(meets, reach[None, :], -np.inf).max(axis=1)
        keep = need > -np.inf
        v_lo, v_hi = model.actuator_ctrlrange[drive] if model.actuator_ctrllimited[drive] else (-np.inf, np.inf)
        return ContactGuard(
            (box_low[keep, :2] + box_high[keep, :2]) / 2,
            (box_high[keep, :2] - box_low[keep, :2]) / 2,
            need[keep],
            int(base_qpos[0]),
            int(base_qpos[1]),
            int(base_dof[0]),
            int(base_dof[1]),
            float(max(abs(v_lo), abs(v_hi))),
        )

    def free_substeps(self, data: mujoco.MjData, dt: float, n: int, setpoint: float | None = None) -> int:
        """How many of the next `n` substeps of `dt` seconds can find no contact (0 to n); `setpoint`:
        the largest drive setpoint magnitude over them (default: the drive's control limit)."""
        if not len(self.need):
            return n
        qpos, qvel = data.qpos, data.qvel
        setpoint = self.drive_max if setpoint is None else min(setpoint, self.drive_max)
        speed = max(math.hypot(qvel[self.vx_adr], qvel[self.vy_adr]), setpoint) + SPEED_SLACK
        x, y = float(qpos[self.x_adr]), float(qpos[self.y_adr])
        last_x, last_y, last_room = self._last
        # Moving by d shrinks the room by at most d: when that alone leaves enough, skip the box test.
        room = last_room - math.hypot(x - last_x, y - last_y)
        if room < n * speed * dt:
            gap = np.maximum(np.abs(np.array([x, y]) - self.centre) - self.half, 0.0)  # [B, 2]
            room = float((np.sqrt(np.einsum("bi,bi->b", gap, gap)) - self.need).min()) - MARGIN
            self._last[:] = x, y, room
        if room <= 0:
            return 0
        return min(n, int(room / (speed * dt)))
