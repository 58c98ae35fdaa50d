import math

import numpy as np
import pytest

import sim  # noqa: F401
import mujoco

from robots.planner import OccupancyGrid
from sim.freespace import approach_points
from sim.homes import generate_home
from eval.env.world import World


@pytest.fixture(scope="module")
def scene():
    """The robot at the front of a table, an object on the table's near half."""
    home = next(h for h in map(generate_home, range(50)) if any(r.cls == "DiningTable" for r in h.receptacles))
    grid = OccupancyGrid.from_home(home)
    rec = next(r for r in home.receptacles if r.cls == "DiningTable")
    stand = next(p for p in approach_points(rec) if grid.is_free(p))
    yaw = math.atan2(rec.box[1] - stand[1], rec.box[0] - stand[0])
    world = World(home, (stand[0], stand[1], yaw))
    boxes = np.zeros((len(home.objects), 6))
    boxes[:, 2], boxes[:, 3:] = -5.0, 0.1
    size = home.objects[0].size
    towards = (np.array(rec.box[:2]) - stand) / np.linalg.norm(np.array(rec.box[:2]) - stand)
    xy = np.array(rec.box[:2]) - towards * 0.3
    boxes[0] = [xy[0], xy[1], rec.surface[4] + size[2] / 2, *size]
    world.teleport_objects(boxes)
    world.robot.set_posture(world.data, 0.15, 0.0, -0.5)
    mujoco.mj_forward(world.model, world.data)
    yield world, yaw, boxes
    world.close()


def _reset(world, yaw, boxes):
    x, y, _ = world.robot.base_pose(world.data)
    world.robot.set_base_pose(world.data, x, y, yaw)
    world.teleport_objects(boxes)


def test_teleport_moves_mocap_bodies(scene):
    world, yaw, boxes = scene
    _reset(world, yaw, boxes)
    assert np.allclose(world.data.xpos[world.object_bodies[0]], world.object_boxes[0, :3])


def test_object_in_front_is_visible(scene):
    world, yaw, boxes = scene
    _reset(world, yaw, boxes)
    assert world.horizontal_distance(0) <= 1.25
    assert world.target_pixels(0) >= world.visibility.min_pixels
    assert world.ray_reaches(0)
    assert world.visible(0)
    assert world.render("rgb").shape == (world.visibility.height, world.visibility.width, 3)
    depth = world.render("depth")
    assert depth.shape == (world.visibility.height, world.visibility.width) and 0.2 < np.median(depth) < 10


def test_turned_away_or_far_is_not_visible(scene):
    world, yaw, boxes = scene
    _reset(world, yaw, boxes)
    x, y, _ = world.robot.base_pose(world.data)
    world.robot.set_base_pose(world.data, x, y, yaw + math.pi)
    mujoco.mj_forward(world.model, world.data)
    assert world.target_pixels(0) == 0 and not world.visible(0)
    world.robot.set_base_pose(world.data, x, y, yaw)
    mujoco.mj_forward(world.model, world.data)
    boxes = world.object_boxes.copy()
    boxes[0, :2] += 5.0 * (boxes[0, :2] - [x, y]) / np.linalg.norm(boxes[0, :2] - [x, y])
    world.teleport_objects(boxes)
    assert world.horizontal_distance(0) > 1.25 and not world.visible(0)


def test_occluded_object_fails_the_ray_check(scene):
    world, yaw, boxes = scene
    _reset(world, yaw, boxes)
    assert world.visible(0)
    hidden = boxes.copy()
    rec = next(r for r in world.home.receptacles if r.cls == "DiningTable")
    hidden[0, 2] = rec.surface[4] - 0.1  # just under the table top
    world.teleport_objects(hidden)
    assert world.horizontal_distance(0) <= 1.25
    assert not world.ray_reaches(0) and not world.visible(0)


def _plain(renderer: mujoco.Renderer, world, kind: str) -> np.ndarray:
    """A plain `mujoco.Renderer`'s frame of the head camera, segmentation as `World.render` gives it."""
    renderer.update_scene(world.data, camera=world.robot.camera)
    if kind == "rgb":
        return renderer.render().copy()
    renderer.enable_segmentation_rendering()
    try:
        image = renderer.render()
    finally:
        renderer.disable_segmentation_rendering()
    return np.where(image[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), image[..., 0], -1)


def _views(world, yaw, boxes, poses):
    """Turn the robot (base yaw offset, head tilt) through `poses`, yielding after each; restore after."""
    _reset(world, yaw, boxes)
    x, y, _ = world.robot.base_pose(world.data)
    try:
        for turn, tilt in poses:
            world.robot.set_base_pose(world.data, x, y, yaw + turn)
            world.robot.set_posture(world.data, 0.15, 0.0, tilt)
            mujoco.mj_forward(world.model, world.data)
            yield
    finally:
        world.robot.set_posture(world.data, 0.15, 0.0, -0.5)
        _reset(world, yaw, boxes)
        mujoco.mj_forward(world.model, world.data)


def test_segmentation_does_not_depend_on_multisampling(scene):
    """The world's renderer has no MSAA (cheap RGB frames); visibility must be what a 4x MSAA context sees."""
    world, yaw, boxes = scene
    assert world.model.vis.quality.offsamples == 0
    world.model.vis.quality.offsamples = 4
    msaa = mujoco.Renderer(world.model, height=world.visibility.height, width=world.visibility.width)
    world.model.vis.quality.offsamples = 0
    try:
        for _ in _views(world, yaw, boxes, [(turn, -0.5) for turn in np.linspace(-0.6, 0.6, 5)]):
            ours = world.render("segmentation")
            assert (ours >= 0).any() and np.array_equal(ours, _plain(msaa, world, "segmentation"))
    finally:
        msaa.close()


def test_segmentation_does_not_depend_on_the_ground_grid(scene):
    """The ground plane is drawn on a coarse grid (cheap frames); every pixel must be what the fine
    0.1 m grid gives, looking down at the floor and across the room."""
    import copy

    from sim.mjcf import GROUND_GRID_M

    world, yaw, boxes = scene
    ground = world.model.geom("ground").id
    assert world.model.geom_size[ground, 2] == GROUND_GRID_M > 0.1
    fine_model = copy.copy(world.model)
    fine_model.geom_size[ground, 2] = 0.1
    fine = mujoco.Renderer(fine_model, height=world.visibility.height, width=world.visibility.width)
    try:
        for _ in _views(world, yaw, boxes, ((0.0, -0.5), (1.5, -1.0), (3.0, 0.0), (-1.5, -0.8))):
            ours = world.render("segmentation")
            assert (ours >= 0).any() and np.array_equal(ours, _plain(fine, world, "segmentation"))
    finally:
        fine.close()


def test_culled_lean_frames_equal_mujoco_renderer_frames(scene):
    """`CameraRenderer` skips geoms outside the view and reads pixels its own way: RGB and segmentation
    must equal a plain `mujoco.Renderer`'s, in views that cull many geoms and few."""
    world, yaw, boxes = scene
    plain = mujoco.Renderer(world.model, height=world.visibility.height, width=world.visibility.width)
    culled = []
    try:
        for _ in _views(world, yaw, boxes, ((0.0, -0.5), (1.2, -0.2), (2.5, 0.3), (-1.5, -1.0), (3.1, 0.0))):
            assert np.array_equal(world.render("rgb"), _plain(plain, world, "rgb"))
            culled.append(world._renderer.culler.cull(world._renderer.scene, world.data))
            assert np.array_equal(world.render("segmentation"), _plain(plain, world, "segmentation"))
    finally:
        plain.close()
    assert max(culled) > 10 and min(culled) < max(culled)  # the views did hide geoms, not all alike
