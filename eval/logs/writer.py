"""Writing episode logs: one MCAP file per episode, through Foxglove's SDK (`EpisodeLogger`, an
`eval.logs.interface.EpisodeLog`).

Usage (the episode loop; `t` is simulated time in seconds and becomes every message's log time):

    with EpisodeLogger(out / "episode_0001.mcap", image_every=5) as log:
        log.metadata({"home": 3, "method": "flowmaps", ...})
        log.scene(home, object_boxes, target_index, t=0.0)
        log.predictions(0.0, samples, goals)
        log.path(0.0, "planned", waypoints)
        for each tick:
            log.pose(t, x, y, yaw, (data.cam_xpos[cam], data.cam_xmat[cam]))
            log.image(t, lambda: world.render("rgb"))   # rendered only on the frames that are written
        log.event(t, "info", "target seen")
        log.outcome({"success": True, ...})

Topics (`eval.logs.schemas`), all with Foxglove's standard schemas except the three JSON ones:
    /tf                    foxglove.FrameTransforms  world -> base, base -> camera (optical: z forward, y down)
    /camera/image          foxglove.CompressedImage  JPEG head-camera frames, every `image_every`-th call
    /scene                 foxglove.SceneUpdate      floor, walls, receptacles, objects, target (cubes, labels)
    /predictions/samples   foxglove.SceneUpdate      the method's samples (small spheres)
    /predictions/goals     foxglove.SceneUpdate      ranked goals: sphere sized by mass, rank label, metadata
    /belief                foxglove.SceneUpdate      the belief search's masses: each receptacle top shaded by its mass
    /paths                 foxglove.SceneUpdate      one line strip per path name (same name replaces)
    /events                foxglove.Log              goal reached, target seen, failure, crash
    /llm                   JSON (flowmaps.LLMExchange) an LLM method's prompts and replies, with the repairs made
    /episode/metadata      JSON (flowmaps.EpisodeMetadata)
    /episode/outcome       JSON (flowmaps.EpisodeOutcome)

Given a `LiveStream` (`eval.logs.live`), every message also goes to the stream's channel of its topic; the
file is the same. The file is written in LZ4 chunks (the `mcap` reader has no zstd without the `zstandard` package) and
flushed at every event; leaving the `with` block on an exception logs the exception on /events and closes
the file, so a crashed episode still leaves a readable log. Reading: `eval.logs.reader`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sim.homespec import HomeSpec
from sim.raster import wall_rect

import cv2
import foxglove
import mujoco
import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove.messages import (
    Color,
    CompressedImage,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from eval.logs.interface import EpisodeLog
from eval.logs.schemas import BASE, CAMERA, WORLD, episode_channels

if TYPE_CHECKING:
    from eval.logs.live import LiveStream

LOG_LEVELS = {
    "debug": LogLevel.Debug,
    "info": LogLevel.Info,
    "warning": LogLevel.Warning,
    "error": LogLevel.Error,
    "fatal": LogLevel.Fatal,
}

# MuJoCo cameras look along -z with +y up; Foxglove's camera frames look along +z with +y down: the
# optical frame is MuJoCo's camera frame times diag(1, -1, -1) (`EpisodeLogger.pose`).
_PATH_Z = 0.02  # 2-D paths are drawn just above the floor
_COLORS = {
    "floor": (0.85, 0.85, 0.85, 0.4),
    "wall": (0.45, 0.45, 0.5, 1.0),
    "receptacle": (0.72, 0.55, 0.38, 0.7),
    "object": (0.2, 0.45, 0.85, 1.0),
    "target": (0.95, 0.1, 0.1, 1.0),
    "sample": (0.6, 0.2, 0.8, 0.6),
    "label": (1.0, 1.0, 1.0, 1.0),
}
_PATH_COLORS = (
    (0.1, 0.5, 1.0, 1.0),
    (1.0, 0.55, 0.0, 1.0),
    (0.2, 0.75, 0.3, 1.0),
    (0.9, 0.2, 0.6, 1.0),
    (0.5, 0.3, 0.1, 1.0),
    (0.0, 0.7, 0.7, 1.0),
)


def _nanoseconds(t: float) -> int:
    return round(t * 1e9)


def _timestamp(t: float) -> Timestamp:
    ns = _nanoseconds(t)
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _color(rgba) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(position, quaternion_wxyz=(1.0, 0.0, 0.0, 0.0)) -> Pose:
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    return Pose(
        position=Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
    )


def _cube(box, rgba) -> CubePrimitive:
    return CubePrimitive(
        pose=_pose(box[:3]), size=Vector3(x=float(box[3]), y=float(box[4]), z=float(box[5])), color=_color(rgba)
    )


def _label(position, text: str) -> TextPrimitive:
    return TextPrimitive(
        pose=_pose(position),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=_color(_COLORS["label"]),
        text=text,
    )


def _metadata(info: dict) -> list[KeyValuePair]:
    """Entity metadata, shown by Foxglove on selection: string pairs."""
    return [KeyValuePair(key=key, value=str(value)) for key, value in info.items()]


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable; pass numbers, strings, lists or dicts")


def _goal_fields(goal) -> tuple[np.ndarray, float | None, int | None]:
    """A ranked goal as (point, mass, receptacle): a `Goal` object or a (point, mass) pair."""
    if hasattr(goal, "point"):
        return np.asarray(goal.point, dtype=float), goal.mass, getattr(goal, "receptacle", None)
    point, mass = goal
    return np.asarray(point, dtype=float), mass, None


class EpisodeLogger(EpisodeLog):
    """Writes one episode to one MCAP file; a context manager that closes the file even on exceptions."""

    def __init__(
        self,
        path: str | Path,
        image_every: int = 5,
        jpeg_quality: int = 85,
        overwrite: bool = False,
        destination: str | Path | None = None,
        live: LiveStream | None = None,
    ):
        """`destination`: where the file will end up when it is written elsewhere first (a cluster worker
        returns it as bytes): what the outcome names under "mcap" (default `path`). `live`: a stream that
        every message also goes to (`eval.logs.live`); the file is the same with or without one."""
        if image_every < 1:
            raise ValueError(f"image_every must be >= 1 (1 = every call), got {image_every}")
        self.file = Path(path)
        self.destination = Path(destination) if destination is not None else self.file
        if self.file.exists() and not overwrite:
            raise FileExistsError(f"{self.file} exists: delete it or pass overwrite=True to replace it")
        self.file.parent.mkdir(parents=True, exist_ok=True)
        self.image_every = image_every
        self.jpeg_quality = jpeg_quality
        self.last_time = 0.0
        self._image_calls = 0
        self._path_colors: dict[str, tuple] = {}
        self._rotation, self._quat = np.empty(9), np.empty(4)  # scratch for `pose`
        # A context of our own: several loggers (or other SDK users) in one process never share channels.
        context = self._context = foxglove.Context()  # its channels close when it is dropped
        self._writer = foxglove.open_mcap(
            self.file,
            allow_overwrite=overwrite,
            context=context,
            writer_options=MCAPWriteOptions(compression=MCAPCompression.Lz4, profile="foxglove"),
        )
        c = episode_channels(context)
        if live is not None:  # every message also to the stream's channel of its topic
            c = live.episode(c)
        self._tf, self._camera, self._events, self._llm = c["/tf"], c["/camera/image"], c["/events"], c["/llm"]
        self._scene, self._samples, self._goals = c["/scene"], c["/predictions/samples"], c["/predictions/goals"]
        self._belief, self._paths = c["/belief"], c["/paths"]
        self._metadata, self._outcome = c["/episode/metadata"], c["/episode/outcome"]

    def __enter__(self) -> EpisodeLogger:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        try:
            if exc is not None and self._writer is not None:
                self.event(self.last_time, "fatal", f"episode crashed: {exc_type.__name__}: {exc}")
        finally:
            self.close()

    def close(self) -> None:
        """Finish the file (summary, indexes); safe to call twice."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def _log_time(self, t: float) -> int:
        if self._writer is None:
            raise RuntimeError(f"the episode log {self.file} is closed; open a new EpisodeLogger")
        if not math.isfinite(t) or t < self.last_time:
            raise ValueError(
                f"log time {t} s is before the previous message ({self.last_time} s); "
                "pass the simulated time, which never goes back"
            )
        self.last_time = float(t)
        return _nanoseconds(t)

    def _json(self, channel: foxglove.Channel, info: dict) -> None:
        data = json.dumps(info, default=_json_default, sort_keys=True).encode()
        channel.log(data, log_time=self._log_time(self.last_time))

    def metadata(self, info: dict) -> None:
        """The episode's configuration (home, habit, method, target, tau, tau_f, seed ...) at the latest time."""
        self._json(self._metadata, info)

    def outcome(self, info: dict) -> None:
        """The episode's result and metrics (success, found depth, SPL, failure ...) at the latest time,
        with this log's file under "mcap"."""
        self._json(self._outcome, {**info, "mcap": str(self.destination)})

    def pose(self, t: float, x: float, y: float, yaw: float, camera_pose=None) -> None:
        """Base pose on the floor; `camera_pose` = (position [3], rotation [3, 3] or MuJoCo's flat [9]) in
        the world frame with MuJoCo's camera axes (e.g. `data.cam_xpos[i], data.cam_xmat[i]`), or None."""
        log_time = self._log_time(t)
        stamp = _timestamp(t)
        transforms = [
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=WORLD,
                child_frame_id=BASE,
                translation=Vector3(x=float(x), y=float(y), z=0.0),
                rotation=Quaternion(w=math.cos(yaw / 2), z=math.sin(yaw / 2)),
            )
        ]
        if camera_pose is not None:
            # base -> camera = Rz(-yaw) (camera - base) and Rz(-yaw) R_cam diag(1, -1, -1), in scalars:
            # this runs every control tick, where numpy's per-call cost on 3-vectors was 60 % of the message.
            px, py, pz = (float(v) for v in np.ravel(camera_pose[0]))
            r = np.ravel(camera_pose[1]).tolist()
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = px - x, py - y
            rows = self._rotation
            rows[0:3] = (c * r[0] + s * r[3], -(c * r[1] + s * r[4]), -(c * r[2] + s * r[5]))
            rows[3:6] = (c * r[3] - s * r[0], -(c * r[4] - s * r[1]), -(c * r[5] - s * r[2]))
            rows[6:9] = (r[6], -r[7], -r[8])
            mujoco.mju_mat2Quat(self._quat, rows)
            w, qx, qy, qz = self._quat.tolist()
            transforms.append(
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=BASE,
                    child_frame_id=CAMERA,
                    translation=Vector3(x=c * dx + s * dy, y=c * dy - s * dx, z=pz),
                    rotation=Quaternion(x=qx, y=qy, z=qz, w=w),
                )
            )
        self._tf.log(FrameTransforms(transforms=transforms), log_time=log_time)

    def image(self, t: float, rgb: np.ndarray | Callable[[], np.ndarray]) -> bool:
        """Log every `image_every`-th call's frame (HxWx3 uint8 RGB) as JPEG; `rgb` may be a function that
        renders it, called only for frames that are written. Returns whether this frame was written."""
        log_time = self._log_time(t)
        due = self._image_calls % self.image_every == 0
        self._image_calls += 1
        if not due:
            return False
        frame = np.asarray(rgb() if callable(rgb) else rgb)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"image must be an HxWx3 uint8 RGB array, got {frame.dtype} {frame.shape}")
        ok, jpeg = cv2.imencode(".jpg", frame[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise RuntimeError(f"OpenCV could not JPEG-encode a {frame.shape} frame")
        message = CompressedImage(timestamp=_timestamp(t), frame_id=CAMERA, data=jpeg.tobytes(), format="jpeg")
        self._camera.log(message, log_time=log_time)
        return True

    def scene(self, home: HomeSpec, object_boxes, target_index: int, t: float = 0.0) -> None:
        """Floor, walls, receptacles and objects (boxes [N_obj, 6] in `home.objects` order) as cubes; the
        target object `target_index` is the red one."""
        boxes = np.asarray(object_boxes, dtype=float)
        if boxes.shape != (len(home.objects), 6):
            raise ValueError(
                f"object_boxes must have shape [{len(home.objects)}, 6] (one box per home object), got {boxes.shape}"
            )
        if not 0 <= target_index < len(home.objects):
            raise ValueError(f"target_index {target_index} is not an object index (0..{len(home.objects) - 1})")
        stamp = _timestamp(t)

        def entity(name: str, cubes, texts=(), info=None) -> SceneEntity:
            return SceneEntity(
                timestamp=stamp,
                frame_id=WORLD,
                id=name,
                cubes=list(cubes),
                texts=list(texts),
                metadata=_metadata(info or {}),
            )

        floor = [
            _cube(((x0 + x1) / 2, (y0 + y1) / 2, -0.005, x1 - x0, y1 - y0, 0.01), _COLORS["floor"])
            for room in home.rooms
            for x0, y0, x1, y1 in room.rects
        ]
        walls = []
        for wall in home.walls:
            x0, y0, x1, y1 = wall_rect(wall)
            walls.append(
                _cube(
                    ((x0 + x1) / 2, (y0 + y1) / 2, wall.bottom + wall.height / 2, x1 - x0, y1 - y0, wall.height),
                    _COLORS["wall"],
                )
            )
        recs = [r.box for r in home.receptacles]
        rec_labels = [_label((b[0], b[1], b[2] + b[5] / 2 + 0.1), r.cls) for r, b in zip(home.receptacles, recs)]
        others = [k for k in range(len(boxes)) if k != target_index]
        target = boxes[target_index]
        self._scene.log(
            SceneUpdate(
                entities=[
                    entity("floor", floor),
                    entity("walls", walls),
                    entity("receptacles", [_cube(b, _COLORS["receptacle"]) for b in recs], rec_labels),
                    entity(
                        "objects",
                        [_cube(boxes[k], _COLORS["object"]) for k in others],
                        [_label((*boxes[k][:2], boxes[k][2] + 0.15), home.objects[k].cls) for k in others],
                    ),
                    entity(
                        "target",
                        [_cube(target, _COLORS["target"])],
                        [_label((*target[:2], target[2] + 0.25), f"target: {home.objects[target_index].cls}")],
                        {"index": target_index, "class": home.objects[target_index].cls},
                    ),
                ]
            ),
            log_time=self._log_time(t),
        )

    def predictions(self, t: float, samples, goals: Sequence) -> None:
        """The method's samples (points [N, 3], or boxes [N, 6] whose centres are used; N may be 0) and its
        ranked goals (best first), each a `Goal` (point, mass, receptacle) or a (point, mass) pair; mass may
        be None. The ranked list replaces the previous one (online planners pass the list so far)."""
        points = np.asarray(samples, dtype=float)
        if points.size == 0:
            points = points.reshape(0, 3)
        if points.ndim != 2 or points.shape[1] not in (3, 6):
            raise ValueError(f"samples must be points [N, 3] or boxes [N, 6] (N may be 0), got {points.shape}")
        log_time = self._log_time(t)
        stamp = _timestamp(t)
        spheres = [
            SpherePrimitive(pose=_pose(p[:3]), size=Vector3(x=0.08, y=0.08, z=0.08), color=_color(_COLORS["sample"]))
            for p in points
        ]
        self._samples.log(
            SceneUpdate(entities=[SceneEntity(timestamp=stamp, frame_id=WORLD, id="samples", spheres=spheres)]),
            log_time=log_time,
        )
        entities = []
        for rank, goal in enumerate(goals, start=1):
            point, mass, receptacle = _goal_fields(goal)
            diameter = 0.25 if mass is None else 0.15 + 0.6 * math.sqrt(max(float(mass), 0.0))
            shade = min((rank - 1) / 9, 1.0)  # rank 1 bright yellow, rank 10 and beyond dark orange
            info = {
                "rank": rank,
                "mass": "" if mass is None else f"{float(mass):.4f}",
                "receptacle": "" if receptacle is None else receptacle,
            }
            label = str(rank) if mass is None else f"{rank} ({float(mass):.2f})"
            entities.append(
                SceneEntity(
                    timestamp=stamp,
                    frame_id=WORLD,
                    id=f"goal_{rank}",
                    spheres=[
                        SpherePrimitive(
                            pose=_pose(point),
                            size=Vector3(x=diameter, y=diameter, z=diameter),
                            color=_color((1.0, 0.9 - 0.5 * shade, 0.1, 0.8)),
                        )
                    ],
                    texts=[_label((point[0], point[1], point[2] + diameter / 2 + 0.15), label)],
                    metadata=_metadata(info),
                )
            )
        deletion = SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All)
        self._goals.log(SceneUpdate(deletions=[deletion], entities=entities), log_time=log_time)

    def belief(self, t: float, home: HomeSpec, masses: dict[int, float]) -> None:
        """The belief over receptacles (index -> mass, summing to 1) at time t: a thin cube over each top
        with mass, more opaque the heavier; the receptacle and its mass in the metadata."""
        heaviest = max(masses.values(), default=0.0)
        cubes, info = [], {}
        for r, mass in sorted(masses.items()):
            if mass <= 0:
                continue
            x0, y0, x1, y1, z = home.receptacles[r].surface
            alpha = 0.15 + 0.8 * mass / heaviest
            cubes.append(
                CubePrimitive(
                    pose=_pose(((x0 + x1) / 2, (y0 + y1) / 2, z + 0.01)),
                    size=Vector3(x=x1 - x0, y=y1 - y0, z=0.02),
                    color=_color((0.1, 0.45, 0.95, alpha)),
                )
            )
            info[str(r)] = f"{mass:.4f}"
        self._belief.log(
            SceneUpdate(
                entities=[
                    SceneEntity(
                        timestamp=_timestamp(t), frame_id=WORLD, id="belief", cubes=cubes, metadata=_metadata(info)
                    )
                ]
            ),
            log_time=self._log_time(t),
        )

    def path(self, t: float, name: str, points) -> None:
        """A path (points [N, 2] on the floor or [N, 3]) as a line strip named `name` ("planned",
        "executed", "attempt_2" ...); a later path with the same name replaces it."""
        if not name:
            raise ValueError("a path needs a non-empty name, e.g. 'planned' or 'executed'")
        xyz = np.asarray(points, dtype=float)
        if xyz.ndim != 2 or xyz.shape[1] not in (2, 3):
            raise ValueError(f"path {name!r}: points must have shape [N, 2] or [N, 3], got {xyz.shape}")
        if xyz.shape[1] == 2:
            xyz = np.column_stack([xyz, np.full(len(xyz), _PATH_Z)])
        rgba = self._path_colors.setdefault(name, _PATH_COLORS[len(self._path_colors) % len(_PATH_COLORS)])
        line = LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            pose=_pose((0, 0, 0)),
            thickness=0.05,
            points=[Point3(x=p[0], y=p[1], z=p[2]) for p in xyz],
            color=_color(rgba),
        )
        self._paths.log(
            SceneUpdate(entities=[SceneEntity(timestamp=_timestamp(t), frame_id=WORLD, id=name, lines=[line])]),
            log_time=self._log_time(t),
        )

    def llm(self, t: float, exchange: dict) -> None:
        """One LLM request and its reply (prompt, reply, repairs ...) at time t."""
        data = json.dumps(exchange, default=_json_default, sort_keys=True).encode()
        self._llm.log(data, log_time=self._log_time(t))

    def event(self, t: float, level: str, text: str) -> None:
        """An episode event ("goal 1 reached", "target seen", "step budget exhausted") as a Foxglove Log;
        the file is flushed so that everything up to the event survives a hard crash."""
        if level not in LOG_LEVELS:
            raise ValueError(f"unknown log level {level!r}; use one of {', '.join(LOG_LEVELS)}")
        self._events.log(
            Log(timestamp=_timestamp(t), level=LOG_LEVELS[level], message=text, name="episode"),
            log_time=self._log_time(t),
        )
        self._writer.flush()
