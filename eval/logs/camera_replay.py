"""The episode video's camera panel, re-rendered from an episode's log (`CameraReplay`): the home
rebuilt from its seed (`sim.homes.generate_home`, checked against the logged scene), the objects at their
logged boxes (/scene, at tau_f), the robot's base at the frame's pose and a camera at the logged
head-camera pose (/tf base -> camera, interpolated between the ticks), so the view moves on every frame
in which the robot does."""

from __future__ import annotations

import bisect
import math

import sim  # noqa: F401  (MUJOCO_GL before mujoco loads)
from sim.homes import generate_home
from sim.mjcf import home_spec
from sim.render import CameraRenderer

import mujoco
import numpy as np

from eval.logs.reader import LogReadError
from robots.tiago import CAMERA_ASPECT, CAMERA_FOVY_DEG, attach_robot

# The head camera relative to the base where the log has no base -> camera transform: the drive posture
# (torso up, head tilted 0.45 rad down; eval.env.episodes.DRIVE_POSTURE), MuJoCo camera axes.
_DEFAULT_CAMERA_OFFSET = (0.12, 0.0, 1.37)
_DEFAULT_CAMERA_TILT = -0.45
_OPTICAL = np.diag([1.0, -1.0, -1.0])  # Foxglove's optical camera axes <-> MuJoCo's (writer.py)


def _quat_matrix(q) -> np.ndarray:
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(q, dtype=float))
    return matrix.reshape(3, 3)


def _matrix_quat(matrix: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(matrix, dtype=float).reshape(9))
    return q


def _default_camera() -> tuple[np.ndarray, np.ndarray]:
    """(offset [3], quaternion) base -> camera of the drive posture, MuJoCo camera axes."""
    c, s = math.cos(_DEFAULT_CAMERA_TILT), math.sin(_DEFAULT_CAMERA_TILT)
    forward, up, right = np.array([c, 0.0, s]), np.array([-s, 0.0, c]), np.array([0.0, -1.0, 0.0])
    return np.array(_DEFAULT_CAMERA_OFFSET), _matrix_quat(np.column_stack([right, up, -forward]))


def logged_objects(scene: dict[str, dict], n_objects: int) -> np.ndarray:
    """The objects' boxes [N_obj, 6] in `home.objects` order from a /scene state (the writer logs the
    others in order under "objects" and the target, with its index, under "target")."""
    target = scene.get("target", {})
    index = {pair["key"]: pair["value"] for pair in target.get("metadata", [])}.get("index")
    others = scene.get("objects", {}).get("cubes", [])
    if index is None or not target.get("cubes") or len(others) != n_objects - 1:
        raise LogReadError(f"the /scene message does not hold the {n_objects} objects of the home")

    def box(cube):
        p, size = cube["pose"]["position"], cube["size"]
        return [p["x"], p["y"], p["z"], size["x"], size["y"], size["z"]]

    order = [k for k in range(n_objects) if k != int(index)]
    boxes = np.zeros((n_objects, 6))
    boxes[order] = [box(c) for c in others]
    boxes[int(index)] = box(target["cubes"][0])
    return boxes


class CameraReplay:
    """The head camera re-rendered from a log: the home rebuilt from its seed, the objects at their
    logged boxes, the robot's base at the frame's base pose and a camera (the head camera's field of
    view) at the logged camera pose. The robot's torso and head are not drawn (the log holds the camera's
    pose, not the posture; the camera sits inside the head); its base is."""

    def __init__(self, track, height: int):  # track: the episode's eval.logs.episode_video.EpisodeTrack
        meta = track.metadata or {}
        if meta.get("home_seed") is None:
            raise LogReadError(f"{track.path}: the metadata has no home_seed to rebuild the home from")
        if not track.poses:
            raise LogReadError(f"{track.path}: no world -> base poses on /tf to place the camera by")
        home = generate_home(int(meta["home_seed"]))
        logged = track.scene.get("receptacles", {}).get("cubes", [])
        rebuilt = [r.box for r in home.receptacles]
        if len(logged) != len(rebuilt) or any(
            abs(c["pose"]["position"]["x"] - b[0]) > 1e-3 or abs(c["pose"]["position"]["y"] - b[1]) > 1e-3
            for c, b in zip(logged, rebuilt)
        ):
            raise LogReadError(
                f"{track.path}: home {home.seed} as generated now differs from the logged scene (another generator?)"
            )
        spec = home_spec(home, logged_objects(track.scene, len(home.objects)))
        _, x, y, yaw = track.poses[0]
        names = attach_robot(spec, x, y, yaw)
        body = spec.worldbody.add_body(name="replay/camera", mocap=True)
        body.add_camera(name="replay/camera", fovy=CAMERA_FOVY_DEG)
        self.model = spec.compile()
        self.model.vis.quality.offsamples = 0  # on llvmpipe 4x MSAA quadruples a frame's cost
        self.data = mujoco.MjData(self.model)
        self.robot = names.bind(self.model)
        upper = self.robot.geoms[self.model.geom_bodyid[self.robot.geoms] != self.robot.base_body]
        self.model.geom_group[upper] = 4  # group 4: not drawn by default
        self.camera = self.model.camera("replay/camera").id
        self._mocap = self.model.body_mocapid[self.model.body("replay/camera").id]
        self.height, self.width = height, int(round(height * CAMERA_ASPECT)) // 2 * 2
        self.renderer = CameraRenderer(self.model, self.camera, self.height, self.width)
        self.pose_times = [t for t, *_ in track.poses]
        self.poses = track.poses
        if track.cameras:
            self.camera_times = [t for t, *_ in track.cameras]
            self.offsets = np.array([p for _, p, _ in track.cameras])
            # optical -> MuJoCo camera axes, as quaternions whose signs follow on (for interpolation)
            quats = [_matrix_quat(_quat_matrix(q) @ _OPTICAL) for _, _, q in track.cameras]
            for k in range(1, len(quats)):
                if np.dot(quats[k], quats[k - 1]) < 0:
                    quats[k] = -quats[k]
            self.quats = np.array(quats)
        else:
            offset, quat = _default_camera()
            self.camera_times, self.offsets, self.quats = [0.0], offset[None], quat[None]

    def camera_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(offset [3], quaternion) base -> camera at t, interpolated between the logged ticks."""
        k = bisect.bisect_right(self.camera_times, t)
        if k == 0 or k == len(self.camera_times):
            k = min(max(k, 1), len(self.camera_times)) - 1
            return self.offsets[k], self.quats[k]
        t0, t1 = self.camera_times[k - 1], self.camera_times[k]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        q = (1 - w) * self.quats[k - 1] + w * self.quats[k]
        return (1 - w) * self.offsets[k - 1] + w * self.offsets[k], q / np.linalg.norm(q)

    def render(self, t: float) -> np.ndarray:
        """The head camera's view at time t, HxWx3 uint8 RGB."""
        x, y, yaw = pose_at(self.poses, self.pose_times, t)
        offset, quat = self.camera_at(t)
        c, s = math.cos(yaw), math.sin(yaw)
        base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.robot.set_base_pose(self.data, x, y, yaw)
        self.data.mocap_pos[self._mocap] = np.array([x, y, 0.0]) + base @ offset
        self.data.mocap_quat[self._mocap] = _matrix_quat(base @ _quat_matrix(quat))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self.renderer.rgb(self.data)

    def close(self) -> None:
        self.renderer.close()


def pose_at(poses: list[tuple[float, float, float, float]], times: list[float], t: float) -> tuple[float, float, float]:
    """The base pose (x, y, yaw) at time t, interpolated between the logged ticks."""
    k = bisect.bisect_right(times, t)
    if k == 0:
        return poses[0][1:]
    if k == len(poses):
        return poses[-1][1:]
    (t0, x0, y0, a0), (t1, x1, y1, a1) = poses[k - 1], poses[k]
    w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
    turn = math.atan2(math.sin(a1 - a0), math.cos(a1 - a0))
    return x0 + w * (x1 - x0), y0 + w * (y1 - y0), a0 + w * turn
