"""Offscreen rendering (EGL): a lean renderer for one fixed camera with view-frustum culling, and a
top-down view of a whole home."""

from __future__ import annotations

import math

import sim  # noqa: F401  (MUJOCO_GL before mujoco)

import mujoco
import numpy as np


class FrustumCuller:
    """Drops from an updated scene the model geoms wholly outside a perspective camera's view.

    MuJoCo draws every geom of the scene, and on llvmpipe each drawn geom costs about 8 us whatever
    its size on screen, most of a head-camera frame in a home where the camera sees a few of ~70
    geoms. A geom whose bounding sphere (centre `geom_xpos`, radius `geom_rbound`) lies wholly on the
    outer side of one of the four side planes, or behind the camera, cannot cover a pixel (unless it
    casts a shadow or shows in a mirror: with shadow-casting lights or reflective materials in the
    model the culler does nothing), so it is turned into mjGEOM_NONE, which `mjr_render` skips; the
    next `update_scene` rebuilds the scene. Planes (radius 0) and non-geom scene entries are always
    drawn. The scene's geom order is fixed by the model and the options, so the map from scene entry
    to model geom is read once per scene size.
    """

    def __init__(self, model: mujoco.MjModel, camera: int, aspect: float, margin: float = 0.01):
        self.model, self.camera, self.margin = model, camera, margin
        half_y = math.radians(model.cam_fovy[camera]) / 2
        half_x = math.atan(math.tan(half_y) * aspect)
        self._sin_cos = np.array([[math.sin(half_x), math.cos(half_x)], [math.sin(half_y), math.cos(half_y)]])
        # Off-screen geoms do show in reflections and cast shadows: with either in the model, cull nothing.
        self.enabled = not ((model.mat_reflectance > 0).any() or model.light_castshadow.any())
        self._entries: np.ndarray | None = None  # scene entries that are model geoms with a radius
        self._geoms: np.ndarray | None = None  # their model geom ids
        self._size = -1

    def _map(self, scene: mujoco.MjvScene) -> None:
        entries, geoms = [], []
        for index in range(scene.ngeom):
            entry = scene.geoms[index]
            if entry.objtype == mujoco.mjtObj.mjOBJ_GEOM and self.model.geom_rbound[entry.objid] > 0:
                entries.append(index)
                geoms.append(entry.objid)
        self._entries, self._geoms, self._size = np.array(entries, dtype=int), np.array(geoms, dtype=int), scene.ngeom

    def outside(self, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
        """[n] whether each of the model geoms `geoms` [n] lies wholly outside the view in `data`'s state:
        its bounding sphere, grown by `margin`, beyond one side plane or behind the camera. Such a geom
        covers no pixel, culled or not (the margin keeps rounding away from the decision); planes
        (radius 0) are never outside. Only meaningful where the culler is `enabled`."""
        rotation = data.cam_xmat[self.camera].reshape(3, 3)
        local = (data.geom_xpos[geoms] - data.cam_xpos[self.camera]) @ rotation  # camera axes, -z forward
        x, y, z = local.T
        rbound = self.model.geom_rbound[geoms]
        radius = rbound + self.margin
        (sin_x, cos_x), (sin_y, cos_y) = self._sin_cos
        return ((z > radius) | (np.abs(x) * cos_x + z * sin_x > radius) | (np.abs(y) * cos_y + z * sin_y > radius)) & (
            rbound > 0
        )

    def cull(self, scene: mujoco.MjvScene, data: mujoco.MjData) -> int:
        """Hide the geoms outside the view in `scene` (just updated from `data`); returns how many."""
        if not self.enabled:
            return 0
        if scene.ngeom != self._size:
            self._map(scene)
        hidden = self._entries[self.outside(data, self._geoms)]
        for index in hidden.tolist():
            scene.geoms[index].type = mujoco.mjtGeom.mjGEOM_NONE
        return len(hidden)


class CameraRenderer(mujoco.Renderer):
    """`mujoco.Renderer` for one fixed camera, with lean RGB and segmentation frames and culling.

    `mujoco.Renderer.render` spends about 0.2 ms a frame in Python (flag copies, fresh buffers, a
    flip, a Python loop over the scene for segmentation ids); on llvmpipe at 160 x 120 that is a
    quarter of a culled frame. `rgb` and `segmentation` draw the same scene into one reused buffer and
    map segmentation colours through a table built once per scene size. Same pixels as the parent's
    `render` (a test compares them); the parent's API (e.g. depth) still works on the same context.
    """

    def __init__(self, model: mujoco.MjModel, camera: int, height: int, width: int, cull: bool = True):
        super().__init__(model, height=height, width=width)
        self._view = mujoco.MjvCamera()
        self._view.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._view.fixedcamid = camera
        self._perturb = mujoco.MjvPerturb()
        self.culler = FrustumCuller(model, camera, width / height) if cull else None
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)
        self._geom_of_colour: np.ndarray | None = None
        self._table_size = -1

    def _draw(self, data: mujoco.MjData, segment: bool) -> np.ndarray:
        """Update, cull, render and read the frame; the returned view is overwritten by the next draw."""
        if self._gl_context:
            self._gl_context.make_current()
        scene = self._scene
        mujoco.mjv_updateScene(
            self._model, data, self._scene_option, self._perturb, self._view, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        if self.culler is not None:
            self.culler.cull(scene, data)
        flags = scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        try:
            mujoco.mjr_render(self._rect, scene, self._mjr_context)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._mjr_context)
        return self._pixels[::-1]  # OpenGL's rows run bottom-up

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """[H, W, 3] uint8."""
        return self._draw(data, segment=False).copy()

    def segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """[H, W] model geom id per pixel, -1 where no geom (background or another object type)."""
        colours = self._draw(data, segment=True).astype(np.int32)
        codes = colours[..., 0] | (colours[..., 1] << 8) | (colours[..., 2] << 16)  # segid + 1, 0 = none
        scene = self._scene
        if scene.ngeom != self._table_size:
            table = np.full(scene.ngeom + 2, -1, dtype=np.int32)
            for index in range(scene.ngeom):
                entry = scene.geoms[index]
                if entry.segid >= 0 and entry.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    table[entry.segid + 1] = entry.objid
            self._geom_of_colour, self._table_size = table, scene.ngeom
        return self._geom_of_colour[codes]


def home_extent(home) -> tuple[float, float, float, float]:
    xs = [v for room in home.rooms for r in room.rects for v in (r[0], r[2])]
    ys = [v for room in home.rooms for r in room.rects for v in (r[1], r[3])]
    return min(xs), min(ys), max(xs), max(ys)


def render_top_down(
    model: mujoco.MjModel, data: mujoco.MjData, home, pixels_per_metre: float = 40.0, margin: float = 0.5
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Orthographic RGB image of the home seen from above, and its (x0, x1, y0, y1) world extent."""
    x0, y0, x1, y1 = home_extent(home)
    x0, y0, x1, y1 = x0 - margin, y0 - margin, x1 + margin, y1 + margin
    limit = min(model.vis.global_.offwidth, model.vis.global_.offheight)
    scale = min(pixels_per_metre, limit / max(x1 - x0, y1 - y0))
    width, height = int((x1 - x0) * scale), int((y1 - y0) * scale)
    model.vis.global_.fovy = y1 - y0  # orthographic free camera: the vertical extent in metres
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.orthographic = 1
    camera.lookat[:] = [(x0 + x1) / 2, (y0 + y1) / 2, 0.0]
    camera.distance, camera.elevation, camera.azimuth = 30.0, -90.0, 90.0
    option = mujoco.MjvOption()
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera, scene_option=option)
        image = renderer.render().copy()
    return image, (x0, x1, y0, y1)
