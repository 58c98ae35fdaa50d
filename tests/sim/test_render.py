"""Offscreen rendering: the lean culling camera renderer against `mujoco.Renderer`, the top-down view."""

import math

import sim  # noqa: F401
from sim.homes import generate_home
from sim.mjcf import compile_home, home_spec
from sim.render import CameraRenderer, render_top_down

import mujoco
import numpy as np
import pytest


def _objects_on_receptacles(home) -> np.ndarray:
    boxes = np.zeros((len(home.objects), 6))
    boxes[:, 3:] = 0.1
    for k in range(len(home.objects)):
        x0, y0, x1, y1, z = home.receptacles[k % len(home.receptacles)].surface
        boxes[k, :3] = (x0 + x1) / 2, (y0 + y1) / 2, z + 0.05
    return boxes


@pytest.fixture(scope="module")
def eye():
    """A home with a fixed camera 1.3 m above its first receptacle, no multisampling (as the world's)."""
    home = generate_home(4)
    spec = home_spec(home, _objects_on_receptacles(home))
    spec.worldbody.add_camera(name="eye", pos=[*home.receptacles[0].box[:2], 1.3], fovy=45)
    model = spec.compile()
    model.vis.quality.offsamples = 0
    return model, mujoco.MjData(model), model.camera("eye").id


def test_culled_lean_frames_equal_mujoco_renderer_frames(eye, plain_frame):
    """RGB and segmentation of `CameraRenderer` equal a plain `mujoco.Renderer`'s, turning the camera all
    around at two tilts: views that cull many geoms and few."""
    model, data, camera = eye
    ours, plain = CameraRenderer(model, camera, 120, 160), mujoco.Renderer(model, 120, 160)
    culled = []
    try:
        for yaw in np.linspace(0.0, 2 * math.pi, 6, endpoint=False):
            for down in (0.0, 0.7):  # below the horizon, radians
                turn, tilt = np.zeros(4), np.zeros(4)
                mujoco.mju_axisAngle2Quat(turn, [0.0, 0.0, 1.0], yaw)
                mujoco.mju_axisAngle2Quat(tilt, [1.0, 0.0, 0.0], math.pi / 2 - down)  # -z (forward) level
                mujoco.mju_mulQuat(model.cam_quat[camera], turn, tilt)
                mujoco.mj_forward(model, data)
                assert np.array_equal(ours.rgb(data), plain_frame(plain, data, camera, "rgb"))
                culled.append(ours.culler.cull(ours.scene, data))
                segmentation = ours.segmentation(data)
                assert (segmentation >= 0).any()
                assert np.array_equal(segmentation, plain_frame(plain, data, camera, "segmentation"))
    finally:
        ours.close()
        plain.close()
    assert max(culled) > 10 and min(culled) < max(culled)  # the views did hide geoms, not all alike


def test_top_down_render_of_a_home():
    home = generate_home(4)
    model = compile_home(home, _objects_on_receptacles(home))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    image, (x0, x1, y0, y1) = render_top_down(model, data, home, pixels_per_metre=10)
    assert image.ndim == 3 and image.shape[2] == 3
    assert image.shape[1] == int((x1 - x0) * 10)
    assert image.std() > 10  # not a blank frame
