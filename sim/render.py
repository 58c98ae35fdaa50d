"""Offscreen rendering (EGL): one reusable renderer per model; a top-down view of a whole home."""

from __future__ import annotations

import sim  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco
import numpy as np


def home_extent(home) -> tuple[float, float, float, float]:
    xs = [v for room in home.rooms for r in room.rects for v in (r[0], r[2])]
    ys = [v for room in home.rooms for r in room.rects for v in (r[1], r[3])]
    return min(xs), min(ys), max(xs), max(ys)


def render_top_down(model: mujoco.MjModel, data: mujoco.MjData, home, pixels_per_metre: float = 40.0,
                    margin: float = 0.5) -> tuple[np.ndarray, tuple[float, float, float, float]]:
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
