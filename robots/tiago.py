"""TIAGo-like mobile robot: PMB2 base, torso lift, pan-tilt head with an RGB-D camera.

`robot_spec()` builds the robot alone as an `MjSpec`; `attach_robot(home_spec, x, y, yaw)` attaches a
copy into a world through a frame and a name prefix, and `RobotNames.bind(model)` gives a `Robot`,
the indices that read and write the robot's state in `MjData`. Facts: `docs/reference/tiago.md`.

Drive design. The base moves on three planar joints (world x, world y, yaw) rather than on wheels
with friction: wheel-floor contact in MuJoCo needs caster wheels, fine contact tuning and small time
steps, and still creeps, while the evaluation only needs unicycle kinematics with real collisions.
Three actuators act at a site at the base centre with gears expressed in the base's own frame:
  - `drive`: velocity servo on the forward speed (ctrl = v, m/s),
  - `turn`: velocity servo on the yaw rate (ctrl = omega, rad/s),
  - `grip`: a stiff damper on the lateral speed with no control input - the tyres' side grip.
So the robot cannot move sideways: the only lateral motion is slip when a contact pushes sideways
harder than `GRIP_FORCE` (about the tyres' friction, mu m g); the grip's ctrl entry is unused.
Every actuator is force-limited, so a blocked robot presses on a wall with at most `DRIVE_FORCE`
and the contact solver keeps the base out (measured: under 7 mm at a 1 m/s impact, 0.1 mm pressing).
The grip is far stiffer than an explicit integrator tolerates, hence the `implicitfast` integrator
(`attach_robot` sets it on the world). Acceleration limits are enforced by whoever writes ctrl
(`robots.stepping.advance_tick` ramps ctrl within a tick).

Joint values are world quantities: the base joints' reference values are the start pose, so
`qpos[base_x, base_y, base_yaw]` is the world pose (x, y, yaw) whatever the start pose was, and
`mj_resetData` puts the robot back at its start pose. Robot geoms collide with the world but not with
each other (contype 2, conaffinity 1 against the world's default 1/1).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import mujoco
import numpy as np

from robots.contact_guard import ContactGuard, box_corners

BASE_RADIUS = 0.27
BASE_MASS = 30.0
COLUMN_MASS = 2.0
TORSO_MASS = 8.0
HEAD_PAN_MASS = 0.5
HEAD_MASS = 1.5
ROBOT_MASS = BASE_MASS + COLUMN_MASS + TORSO_MASS + HEAD_PAN_MASS + HEAD_MASS
BASE_HEIGHT = (0.02, 0.30)  # bottom and top of the base cylinder above the floor (m)
WHEEL_RADIUS = 0.0985
WHEEL_SEPARATION = 0.4044
TORSO_RANGE = (0.0, 0.35)
TORSO_SPEED = 0.07  # m/s
HEAD_PAN_RANGE = (-1.309, 1.309)  # +-75 deg, positive = left
HEAD_TILT_RANGE = (-1.047, 0.785)  # -60..+45 deg, positive = up
CAMERA_HFOV_DEG = 63.0
CAMERA_ASPECT = 4.0 / 3.0  # width / height of the Astra's 640x480 images; render at this aspect
CAMERA_FOVY_DEG = math.degrees(2.0 * math.atan(math.tan(math.radians(CAMERA_HFOV_DEG) / 2.0) / CAMERA_ASPECT))
CAMERA_HEIGHT = 1.07  # m above the floor with the torso down and the head level

DRIVE_FORCE = 200.0  # N, forward force limit of the drive servo
GRIP_FORCE = 400.0  # N, lateral force the tyres hold before slipping (about mu m g)
TURN_TORQUE = 60.0  # N m
SERVO_TIME = 0.02  # s, time constant of the base velocity servos
GRIP_TIME = 0.0005  # s, time constant of the lateral damper (stiff: needs implicitfast)

ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1


@dataclass(frozen=True)
class BaseLimits:
    """PMB2 base controller limits (m/s, m/s^2, rad/s, rad/s^2)."""

    v_max: float = 1.0
    v_min: float = -0.2
    accel: float = 0.5
    omega_max: float = 1.05
    alpha: float = 1.05


PMB2_LIMITS = BaseLimits()

_SLIDE = mujoco.mjtJoint.mjJNT_SLIDE
_HINGE = mujoco.mjtJoint.mjJNT_HINGE
_BOX = mujoco.mjtGeom.mjGEOM_BOX
_CYLINDER = mujoco.mjtGeom.mjGEOM_CYLINDER


def _collision_geom(body: mujoco.MjsBody, name: str, **kwargs) -> mujoco.MjsGeom:
    return body.add_geom(
        name=name,
        contype=ROBOT_CONTYPE,
        conaffinity=ROBOT_CONAFFINITY,
        friction=[0.5, 0.005, 1e-4],
        **kwargs,
    )


def _visual_geom(body: mujoco.MjsBody, **kwargs) -> mujoco.MjsGeom:
    return body.add_geom(contype=0, conaffinity=0, density=0.0, group=1, **kwargs)


def robot_spec() -> mujoco.MjSpec:
    """The robot alone at the origin facing +x, torso down, head level, as its own MjSpec."""
    spec = mujoco.MjSpec()
    spec.modelname = "tiago"
    spec.compiler.degree = False  # every angle here (ranges, references) is in radians
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # for the robot alone; see attach_robot
    white, grey, dark = [0.9, 0.9, 0.9, 1.0], [0.6, 0.6, 0.62, 1.0], [0.15, 0.15, 0.15, 1.0]

    base = spec.worldbody.add_body(name="base")
    base.add_joint(name="base_x", type=_SLIDE, axis=[1, 0, 0])
    base.add_joint(name="base_y", type=_SLIDE, axis=[0, 1, 0])
    base.add_joint(name="base_yaw", type=_HINGE, axis=[0, 0, 1])
    bottom, top = BASE_HEIGHT
    _collision_geom(
        base,
        "base_shell",
        type=_CYLINDER,
        size=[BASE_RADIUS, (top - bottom) / 2, 0],
        pos=[0, 0, (top + bottom) / 2],
        mass=BASE_MASS,
        rgba=white,
    )
    for side in (1, -1):
        _visual_geom(
            base,
            type=_CYLINDER,
            size=[WHEEL_RADIUS, 0.02, 0],
            rgba=dark,
            pos=[0, side * WHEEL_SEPARATION / 2, WHEEL_RADIUS],
            quat=[0.7071068, 0.7071068, 0, 0],
        )
    # Fixed lift column; the torso slides over it, so there is no gap with the torso up.
    _collision_geom(
        base, "column", type=_CYLINDER, size=[0.08, 0.31, 0], pos=[-0.05, 0, 0.61], mass=COLUMN_MASS, rgba=grey
    )
    base.add_site(name="base_centre", pos=[0, 0, 0])

    torso = base.add_body(name="torso", pos=[-0.05, 0, 0], gravcomp=1.0)
    torso.add_joint(
        name="torso_lift",
        type=_SLIDE,
        axis=[0, 0, 1],
        range=list(TORSO_RANGE),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=1.0,
        damping=50.0,
    )
    _collision_geom(
        torso, "torso_shell", type=_BOX, size=[0.11, 0.13, 0.2], pos=[0, 0, 0.75], mass=TORSO_MASS, rgba=white
    )

    pan_height, tilt_offset = 0.97, 0.05  # pan axis above the floor (torso down), tilt axis above it
    head_pan = torso.add_body(name="head_pan", pos=[0.05, 0, pan_height], gravcomp=1.0)
    head_pan.add_joint(
        name="head_pan",
        type=_HINGE,
        axis=[0, 0, 1],
        range=list(HEAD_PAN_RANGE),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.02,
        damping=0.1,
    )
    head_pan.explicitinertial = True  # the neck is a visual geom only; give the pan link its inertia
    head_pan.mass, head_pan.inertia = HEAD_PAN_MASS, [2e-4, 2e-4, 2e-4]
    _visual_geom(head_pan, type=_CYLINDER, size=[0.04, 0.025, 0], rgba=dark)

    head_tilt = head_pan.add_body(name="head_tilt", pos=[0, 0, tilt_offset], gravcomp=1.0)
    head_tilt.add_joint(
        name="head_tilt",
        type=_HINGE,
        axis=[0, -1, 0],
        range=list(HEAD_TILT_RANGE),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.02,
        damping=0.1,
    )
    _collision_geom(
        head_tilt, "head_shell", type=_BOX, size=[0.08, 0.11, 0.065], pos=[0.02, 0, 0.03], mass=HEAD_MASS, rgba=white
    )
    _visual_geom(head_tilt, type=_BOX, size=[0.01, 0.08, 0.015], pos=[0.1, 0, 0.05], rgba=dark)
    camera_z = CAMERA_HEIGHT - pan_height - tilt_offset
    # MuJoCo cameras look along their -z with +y up: -z = body +x (forward), x = body -y (right).
    head_tilt.add_camera(name="head_camera", pos=[0.11, 0, camera_z], xyaxes=[0, -1, 0, 0, 0, 1], fovy=CAMERA_FOVY_DEG)

    def site_actuator(name: str, gear: list[float]) -> mujoco.MjsActuator:
        return spec.add_actuator(
            name=name,
            target="base_centre",
            trntype=mujoco.mjtTrn.mjTRN_SITE,
            gear=gear,
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )

    # Servo gain = inertia / time constant; the yaw inertia (base disc and torso box) need not be exact.
    yaw_inertia = 0.5 * BASE_MASS * BASE_RADIUS**2 + TORSO_MASS * (0.22**2 + 0.26**2) / 12
    drive = site_actuator("drive", [1, 0, 0, 0, 0, 0])
    drive.set_to_velocity(kv=ROBOT_MASS / SERVO_TIME)
    drive.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    drive.ctrlrange = [PMB2_LIMITS.v_min, PMB2_LIMITS.v_max]
    drive.forcerange = [-DRIVE_FORCE, DRIVE_FORCE]
    turn = site_actuator("turn", [0, 0, 0, 0, 0, 1])
    turn.set_to_velocity(kv=yaw_inertia / SERVO_TIME)
    turn.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    turn.ctrlrange = [-PMB2_LIMITS.omega_max, PMB2_LIMITS.omega_max]
    turn.forcerange = [-TURN_TORQUE, TURN_TORQUE]
    grip = site_actuator("grip", [0, 1, 0, 0, 0, 0])
    grip.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    grip.gainprm[0] = 0.0  # no control input: force = -kv * lateral speed
    grip.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    grip.biasprm[:3] = [0.0, 0.0, -ROBOT_MASS / GRIP_TIME]
    grip.forcerange = [-GRIP_FORCE, GRIP_FORCE]

    torso_servo = spec.add_actuator(name="torso_lift", target="torso_lift", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    torso_servo.set_to_position(kp=4000.0, dampratio=1.0, inheritrange=True)
    for joint in ("head_pan", "head_tilt"):
        servo = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        servo.set_to_position(kp=30.0, dampratio=1.0, inheritrange=True)
    return spec


_JOINTS = ("base_x", "base_y", "base_yaw", "torso_lift", "head_pan", "head_tilt")
_ACTUATORS = ("drive", "turn", "grip", "torso_lift", "head_pan", "head_tilt")


@dataclass(frozen=True)
class RobotNames:
    """Full (prefixed) names of an attached robot's elements; `bind` resolves them in a model."""

    prefix: str

    def name(self, element: str) -> str:
        return self.prefix + element

    @property
    def camera(self) -> str:
        return self.name("head_camera")

    @property
    def base_body(self) -> str:
        return self.name("base")

    def bind(self, model: mujoco.MjModel) -> Robot:
        """Indices of this robot in a compiled model."""
        try:
            joints = [model.joint(self.name(j)) for j in _JOINTS]
            actuators = [model.actuator(self.name(a)).id for a in _ACTUATORS]
            camera = model.camera(self.camera).id
            base = model.body(self.base_body).id
        except KeyError as error:
            raise KeyError(
                f"no robot with prefix {self.prefix!r} in this model ({error}); bind the model "
                f"compiled from the spec given to attach_robot(..., prefix={self.prefix!r})"
            ) from None
        subtree = np.flatnonzero(model.body_rootid == model.body_rootid[base])
        geoms = np.flatnonzero(np.isin(model.geom_bodyid, subtree))
        bounds = posture_bounds()
        colliding = np.array([model.geom(self.name(g)).id for g in bounds])
        reach, low, high = np.array(list(bounds.values())).T
        return Robot(
            names=self,
            qpos=np.array([j.qposadr[0] for j in joints]),
            dof=np.array([j.dofadr[0] for j in joints]),
            actuators=np.array(actuators),
            camera=camera,
            base_body=base,
            bodies=subtree,
            geoms=geoms,
            own_geom=np.isin(np.arange(model.ngeom), geoms),
            contact_guard=ContactGuard.build(
                model,
                colliding,
                reach,
                low,
                high,
                np.array([j.qposadr[0] for j in joints[:2]]),
                np.array([j.dofadr[0] for j in joints[:2]]),
                actuators[0],
            ),
        )


@dataclass(frozen=True, eq=False)
class Robot:
    """One robot in a compiled model: indices (joint order `_JOINTS`, actuator order `_ACTUATORS`)
    and the reads/writes of its state in `MjData`."""

    names: RobotNames
    qpos: np.ndarray
    dof: np.ndarray
    actuators: np.ndarray
    camera: int
    base_body: int
    bodies: np.ndarray
    geoms: np.ndarray
    own_geom: np.ndarray  # [ngeom] whether each geom of the model is one of the robot's (a lookup per contact)
    contact_guard: ContactGuard | None = None  # which substeps may skip collision detection (advance_tick)

    @functools.cached_property
    def _base_qpos(self) -> tuple[int, int, int]:
        return tuple(int(i) for i in self.qpos[:3])

    def base_pose(self, data: mujoco.MjData) -> np.ndarray:
        """World pose [x, y, yaw], yaw wrapped to [-pi, pi)."""
        qpos, (i, j, k) = data.qpos, self._base_qpos
        return np.array([qpos[i], qpos[j], (qpos[k] + math.pi) % (2 * math.pi) - math.pi])

    def base_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """[forward, lateral, yaw rate] of the base in its own frame (m/s, m/s, rad/s)."""
        vx, vy, omega = data.qvel[self.dof[:3]]
        yaw = data.qpos[self.qpos[2]]
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * vx + s * vy, -s * vx + c * vy, omega])

    def set_base_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        """Teleport the base at rest (velocities and base commands zeroed); call mj_forward after."""
        data.qpos[self.qpos[:3]] = x, y, yaw
        data.qvel[self.dof[:3]] = 0.0
        data.ctrl[self.actuators[:2]] = 0.0

    def set_posture(self, data: mujoco.MjData, torso: float, pan: float, tilt: float) -> None:
        """Set torso lift and head angles at rest, with the servo targets on them."""
        values = np.array([torso, pan, tilt])
        check_posture(torso=torso, pan=pan, tilt=tilt)
        data.qpos[self.qpos[3:]] = values
        data.qvel[self.dof[3:]] = 0.0
        data.ctrl[self.actuators[3:]] = values

    @property
    def base_actuators(self) -> tuple[int, int]:
        """The indices in `MjData.ctrl` of the base's (v, omega) setpoints."""
        return int(self.actuators[0]), int(self.actuators[1])

    @property
    def torso_actuator(self) -> int:
        """The index in `MjData.ctrl` of the torso lift setpoint."""
        return int(self.actuators[3])

    def base_ctrl(self, data: mujoco.MjData) -> tuple[float, float]:
        """The (v, omega) the base servos are tracking now."""
        v, omega = data.ctrl[self.actuators[:2]]
        return float(v), float(omega)

    def set_base_ctrl(self, data: mujoco.MjData, v: float, omega: float) -> None:
        data.ctrl[self.actuators[:2]] = v, omega

    def torso_ctrl(self, data: mujoco.MjData) -> float:
        return float(data.ctrl[self.actuators[3]])

    def set_torso_ctrl(self, data: mujoco.MjData, lift: float) -> None:
        data.ctrl[self.actuators[3]] = lift

    def head_ctrl(self, data: mujoco.MjData) -> tuple[float, float]:
        """The (pan, tilt) the head servos are tracking now."""
        pan, tilt = data.ctrl[self.actuators[4:]]
        return float(pan), float(tilt)

    def set_head_ctrl(self, data: mujoco.MjData, pan: float, tilt: float) -> None:
        data.ctrl[self.actuators[4:]] = pan, tilt

    def posture(self, data: mujoco.MjData) -> np.ndarray:
        """Measured [torso lift, head pan, head tilt]."""
        return data.qpos[self.qpos[3:]].copy()

    def camera_position(self, data: mujoco.MjData) -> np.ndarray:
        return data.cam_xpos[self.camera].copy()

    def camera_forward(self, data: mujoco.MjData) -> np.ndarray:
        """Unit viewing direction of the head camera in the world (its -z axis)."""
        return -data.cam_xmat[self.camera].reshape(3, 3)[:, 2]

    def max_penetration(self, data: mujoco.MjData) -> float:
        """Deepest penetration (m, >= 0) among the current contacts that involve the robot."""
        contacts = data.contact
        mine = self.own_geom[contacts.geom1] | self.own_geom[contacts.geom2]
        return float(max(0.0, -contacts.dist[mine].min())) if mine.any() else 0.0


POSTURE_STEP = math.radians(2.0)  # spacing of the head angles `posture_bounds` samples


@functools.cache
def posture_bounds() -> dict[str, tuple[float, float, float]]:
    """{collision geom name: (reach, low, high)} of the robot alone, over every posture: the largest
    horizontal distance of the geom from the base's axis, its lowest and highest point above the floor.

    The torso's slide is taken at both ends of its range (a slide moves a geom along a line), the head's
    pan and tilt every POSTURE_STEP over theirs including the ends; between samples a point moves by at
    most its distance from a hinge's axis times half a step per hinge, which widens each bound."""
    model = robot_spec().compile()
    data = mujoco.MjData(model)
    geoms = np.flatnonzero((model.geom_contype | model.geom_conaffinity) > 0)
    names = [model.geom(g).name for g in geoms]
    lift, pan, tilt = (model.joint(j) for j in ("torso_lift", "head_pan", "head_tilt"))
    hinges = np.array([pan.id, tilt.id])
    under = _subtree(model, model.jnt_bodyid[hinges])

    def samples(joint) -> np.ndarray:
        low, high = model.jnt_range[joint.id]
        return np.linspace(low, high, int(math.ceil((high - low) / POSTURE_STEP)) + 1)

    postures = [
        (q_lift, q_pan, q_tilt)
        for q_lift in model.jnt_range[lift.id]
        for q_pan in samples(pan)
        for q_tilt in samples(tilt)
    ]
    xpos, xmat, anchors = [], [], []
    for posture in postures:
        data.qpos[[lift.qposadr[0], pan.qposadr[0], tilt.qposadr[0]]] = posture
        mujoco.mj_kinematics(model, data)
        xpos.append(data.geom_xpos[geoms].copy())
        xmat.append(data.geom_xmat[geoms].copy())
        anchors.append(data.xanchor[hinges].copy())
    xpos, xmat, anchors = np.array(xpos), np.array(xmat), np.array(anchors)
    points = box_corners(model, geoms, xpos, xmat)  # [postures, g, 8, 3]
    horizontal = np.linalg.norm(points[..., :2], axis=3).max(axis=2)
    # an upright cylinder (its own z axis vertical) reaches its radius beyond its centre, less than its box's corners
    cylinder = (np.abs(xmat[..., 8]) > 1 - 1e-12) & (model.geom_type[geoms] == _CYLINDER)
    horizontal = np.where(cylinder, np.linalg.norm(xpos[..., :2], axis=2) + model.geom_size[geoms, 0], horizontal)
    to_axes = np.linalg.norm(points[:, :, :, None, :] - anchors[:, None, None], axis=4).max(axis=2)  # [p, g, hinges]
    slack = (to_axes * under[model.geom_bodyid[geoms]]).sum(axis=2).max(axis=0) * POSTURE_STEP / 2
    reach, low, high = horizontal.max(axis=0), points[..., 2].min(axis=(0, 2)), points[..., 2].max(axis=(0, 2))
    return {
        name: (float(r + s), float(lo - s), float(hi + s)) for name, r, lo, hi, s in zip(names, reach, low, high, slack)
    }


def _subtree(model: mujoco.MjModel, roots: np.ndarray) -> np.ndarray:
    """[nbody, len(roots)] whether each body is in each root's subtree."""
    inside = np.zeros((model.nbody, len(roots)), dtype=bool)
    inside[roots, np.arange(len(roots))] = True
    for b in range(1, model.nbody):  # parents come before their children
        inside[b] |= inside[model.body_parentid[b]]
    return inside


def check_posture(*, torso: float | None = None, pan: float | None = None, tilt: float | None = None) -> None:
    """Raise a ValueError naming the joint range when a torso/head target is out of reach."""
    for name, value, (low, high) in (
        ("torso lift", torso, TORSO_RANGE),
        ("head pan", pan, HEAD_PAN_RANGE),
        ("head tilt", tilt, HEAD_TILT_RANGE),
    ):
        if value is not None and not low - 1e-9 <= value <= high + 1e-9:
            raise ValueError(f"{name} target {value:.4f} is outside its range [{low}, {high}]; clip it")


def attach_robot(home_spec: mujoco.MjSpec, x: float, y: float, yaw: float, prefix: str = "robot/") -> RobotNames:
    """Attach a robot standing at world pose (x, y, yaw) on the floor (z = 0) of `home_spec`.

    The robot goes in through a frame at the start pose; its base joints get that pose as reference,
    so base qpos reads world (x, y, yaw). Sets the world's integrator to implicitfast (the lateral
    grip is a stiff damper). Returns the names to `bind` once the spec is compiled.
    """
    if any(body.name.startswith(prefix) for body in home_spec.bodies):
        raise ValueError(
            f"home_spec already holds elements with prefix {prefix!r}; attach a second robot with another prefix"
        )
    frame = home_spec.worldbody.add_frame(
        name=prefix + "start", pos=[x, y, 0.0], quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    )
    home_spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # before attach: options agree
    home_spec.attach(robot_spec(), prefix=prefix, frame=frame)
    c, s = math.cos(yaw), math.sin(yaw)
    # Slide axes are expressed in the (rotated) frame: counter-rotate them onto world x and y.
    for joint, axis, ref in (
        ("base_x", [c, -s, 0.0], x),
        ("base_y", [s, c, 0.0], y),
        ("base_yaw", [0.0, 0.0, 1.0], yaw),
    ):
        element = home_spec.joint(prefix + joint)
        element.axis = axis
        element.ref = ref
    return RobotNames(prefix)
