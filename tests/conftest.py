"""Fixtures shared by the test packages."""

from __future__ import annotations

from pathlib import Path

import sim as _egl  # noqa: F401  (offscreen EGL for every test module, whichever imports mujoco first)

import pytest


@pytest.fixture(scope="session")
def tiny_data():
    """Builds a tiny data set into a folder: 2 train homes and 2 validation (= minival) homes of a habit."""
    from sim.dataset import build

    def make(root: Path, habit: int = 1) -> Path:
        build(root, habit, n_train=2, n_val=2)
        return root

    return make


@pytest.fixture(scope="session")
def data_root(tmp_path_factory, tiny_data):
    """The tiny data set of habit 1, built once for the session: tests read it and write elsewhere."""
    return tiny_data(tmp_path_factory.mktemp("data"))


@pytest.fixture(scope="session")
def corridor():
    """corridor() -> (raster, obstacles): a 6 x 3 m room whose wall across the middle (x = 2.95..3.05 m)
    leaves a 1 m gap at the top; a fresh obstacle mask on each call, so a test may wall it up."""
    from sim.raster import Raster

    import numpy as np

    def make():
        raster = Raster((0.0, 0.0), 0.05, (120, 60))
        obstacles = np.zeros(raster.shape, dtype=bool)
        obstacles[[0, -1], :] = True
        obstacles[:, [0, -1]] = True
        obstacles[raster.slices((2.95, 0.0, 3.05, 2.0))] = True
        return raster, obstacles

    return make


@pytest.fixture(scope="session")
def plain_frame():
    """plain_frame(renderer, data, camera, kind) -> a plain `mujoco.Renderer`'s frame of `camera`: "rgb"
    [H, W, 3] uint8, or "segmentation" [H, W] model geom id per pixel (-1: none), as the lean renderers
    give it; the reference their frames must equal."""
    import sim  # noqa: F401  (MUJOCO_GL before mujoco)

    import mujoco
    import numpy as np

    def frame(renderer, data, camera: int, kind: str) -> np.ndarray:
        renderer.update_scene(data, camera=camera)
        if kind == "rgb":
            return renderer.render().copy()
        renderer.enable_segmentation_rendering()
        try:
            image = renderer.render()
        finally:
            renderer.disable_segmentation_rendering()
        return np.where(image[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), image[..., 0], -1)

    return frame
