"""The runtime world: a compiled home with the robot attached, objects teleported to their boxes at
any hour, egocentric renders from the head camera and the visibility test that ends a search.

Visibility: the target is seen when at least `min_pixels` of its pixels are in the head camera's
segmentation image (the renderer resolves every occlusion: walls, furniture, other objects) and its
centre is within `visibility_distance` of the robot's vertical axis (horizontal distance, as
AI2-THOR measures it). `ray_reaches` is the ray-cast cross-check (a ray from the camera to the
target's centre or to one of eight points inside its box corners hits it first); the two agree on
about 99 % of random views (benchmarks/visibility.py) and differ mainly on partly occluded objects,
which the pixels count as seen and the rays may miss.
"""

from __future__ import annotations

from dataclasses import dataclass

import sim  # noqa: F401  (MUJOCO_GL before mujoco)
from sim.homespec import HomeSpec
from sim.mjcf import home_spec
from sim.render import CameraRenderer

import mujoco
import numpy as np

from eval.core.protocol import SUCCESS_DISTANCE
from robots.tiago import CAMERA_ASPECT, Robot, attach_robot


@dataclass(frozen=True)
class VisibilityConfig:
    width: int = 160
    min_pixels: int = 10
    distance: float = SUCCESS_DISTANCE

    @property
    def height(self) -> int:
        return round(self.width / CAMERA_ASPECT)


class World:
    """One home, one robot, one reusable offscreen renderer (context creation is costly)."""

    def __init__(
        self,
        home: HomeSpec,
        start: tuple[float, float, float],
        visibility: VisibilityConfig = VisibilityConfig(),
        view_width: int | None = None,
    ):
        """`view_width`: also keep a renderer of that width for the camera images of logs and videos
        (`render_view`); visibility is still decided at the visibility resolution."""
        spec = home_spec(home)
        names = attach_robot(spec, *start)
        self.home = home
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.robot: Robot = names.bind(self.model)
        self.visibility = visibility
        self.object_bodies = np.array([self.model.body(f"obj/{o.cls}").id for o in home.objects], dtype=int)
        self._object_geoms = [np.flatnonzero(self.model.geom_bodyid == body) for body in self.object_bodies]
        self.receptacle_bodies = np.array(
            [self.model.body(f"rec/{r.index}_{r.cls}").id for r in home.receptacles], dtype=int
        )
        self.mocap = self.model.body_mocapid[self.object_bodies]
        self.object_boxes = np.zeros((len(home.objects), 6))
        # No multisampling: on llvmpipe 4x MSAA triples the cost of an RGB frame (the logged camera images),
        # and segmentation, which decides visibility, is rendered without it either way (identical ids).
        self.model.vis.quality.offsamples = 0
        # Geoms outside the head camera's view are not drawn (same pixels, cheaper frames).
        self._renderer = CameraRenderer(self.model, self.robot.camera, visibility.height, visibility.width)
        self._segmentation: tuple | None = None  # (state, image) of the last segmentation render
        self._viewer = (
            None
            if view_width is None
            else CameraRenderer(self.model, self.robot.camera, round(view_width / CAMERA_ASPECT), view_width)
        )
        mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        self._renderer.close()
        if self._viewer is not None:
            self._viewer.close()

    def render_view(self) -> np.ndarray:
        """The head camera's RGB image for logs and videos: at `view_width` when set, else as `render`."""
        return self.render("rgb") if self._viewer is None else self._viewer.rgb(self.data)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def object_index(self, cls: str) -> int:
        for k, obj in enumerate(self.home.objects):
            if obj.cls == cls:
                return k
        raise KeyError(
            f"no {cls!r} in home {self.home.seed}; its objects are {', '.join(o.cls for o in self.home.objects)}"
        )

    def teleport_objects(self, boxes: np.ndarray) -> None:
        """Move every dynamic object (mocap body) to its box [N_obj, 6]."""
        boxes = np.asarray(boxes, dtype=float)
        if boxes.shape != (len(self.home.objects), 6):
            raise ValueError(f"expected boxes of shape ({len(self.home.objects)}, 6), got {boxes.shape}")
        self.object_boxes = boxes.copy()
        self.data.mocap_pos[self.mocap] = boxes[:, :3]
        mujoco.mj_forward(self.model, self.data)

    def set_time(self, trajectory, tau: int) -> None:
        """The world at hour tau of a trajectory (its `boxes` array is [T, N_obj, 6])."""
        self.teleport_objects(trajectory.boxes[tau])

    def render(self, kind: str = "rgb") -> np.ndarray:
        """Head-camera image: 'rgb' [H, W, 3] uint8, 'depth' [H, W] metres, 'segmentation' [H, W] geom id (-1 none;
        read-only, rendered once a state)."""
        renderer = self._renderer
        if kind == "rgb":
            return renderer.rgb(self.data)
        if kind == "segmentation":
            # One render a state: the visibility test and the belief search's evidence ask for the same
            # frame in the same tick. The state is the simulation time, the joints and the moved objects.
            state = (self.data.time, self.data.qpos.tobytes(), self.data.mocap_pos.tobytes())
            if self._segmentation is None or self._segmentation[0] != state:
                image = renderer.segmentation(self.data)
                image.flags.writeable = False  # shared by the callers of this state
                self._segmentation = (state, image)
            return self._segmentation[1]
        if kind != "depth":
            raise ValueError(f"unknown render kind {kind!r}; use 'rgb', 'depth' or 'segmentation'")
        renderer.enable_depth_rendering()
        try:
            renderer.update_scene(self.data, camera=self.robot.camera)
            return renderer.render().copy()
        finally:
            renderer.disable_depth_rendering()

    def target_pixels(self, k: int, segmentation: np.ndarray | None = None) -> int:
        segmentation = self.render("segmentation") if segmentation is None else segmentation
        return int(np.isin(segmentation, self.object_geoms(k)).sum())

    def horizontal_distance(self, k: int) -> float:
        x, y, _ = self.robot.base_pose(self.data)
        return float(np.hypot(self.object_boxes[k, 0] - x, self.object_boxes[k, 1] - y))

    def ray_reaches(self, k: int) -> bool:
        """A ray from the camera hits object k first, aimed at its centre or inside its box corners."""
        start = self.robot.camera_position(self.data)
        centre, half = self.object_boxes[k, :3], self.object_boxes[k, 3:] / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.8 * half
        body = self.object_bodies[k]
        for target in np.vstack([centre, centre + corners]):
            if self._first_hit_body(start, target) == body:
                return True
        return False

    def _first_hit_body(self, start: np.ndarray, target: np.ndarray) -> int:
        """Body of the first non-robot geom on the segment start -> target, -1 when nothing is hit."""
        direction = target - start
        point = start.copy()
        geom = np.array([-1], dtype=np.int32)
        for _ in range(8):  # step past the robot's own geoms (the head holds the camera)
            distance = mujoco.mj_ray(self.model, self.data, point, direction, None, 1, self.robot.base_body, geom)
            if distance < 0 or geom[0] < 0:
                return -1
            if not np.isin(geom[0], self.robot.geoms):
                return int(self.model.geom_bodyid[geom[0]])
            point = point + direction * (distance + 1e-4)
        return -1

    def in_view(self, segmentation: np.ndarray | None = None) -> tuple[list[int], list[int]]:
        """(object indices, receptacle indices) with at least `min_pixels` pixels in the head camera's
        segmentation image now, at any distance: ground-truth perception of the home's vocabulary."""
        segmentation = self.render("segmentation") if segmentation is None else segmentation
        geoms, counts = np.unique(segmentation[segmentation >= 0], return_counts=True)
        pixels = np.bincount(self.model.geom_bodyid[geoms], weights=counts, minlength=self.model.nbody)
        seen = pixels >= self.visibility.min_pixels
        return (
            [int(k) for k in np.flatnonzero(seen[self.object_bodies])],
            [int(r) for r in np.flatnonzero(seen[self.receptacle_bodies])],
        )

    def visible(self, k: int) -> bool:
        """Is object k seen now: close enough and enough of its pixels in the head camera's image.

        Where every geom of the object lies wholly outside the camera's view (`FrustumCuller.outside`)
        it has no pixel, so the frame is not rendered."""
        if self.horizontal_distance(k) > self.visibility.distance:
            return False
        culler = self._renderer.culler
        if culler is not None and culler.enabled and culler.outside(self.data, self.object_geoms(k)).all():
            return 0 >= self.visibility.min_pixels
        return self.target_pixels(k) >= self.visibility.min_pixels

    def object_geoms(self, k: int) -> np.ndarray:
        """Model geom ids of object k."""
        return self._object_geoms[k]
