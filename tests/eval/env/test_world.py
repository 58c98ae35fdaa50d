import math

import sim  # noqa: F401
from sim.freespace import approach_points
from sim.homes import generate_home

import mujoco
import numpy as np
import pytest

from eval.env.visibility_cases import case_home, constructed_cases
from eval.env.world import World
from robots.planner import OccupancyGrid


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


@pytest.fixture(scope="module")
def cases():
    """The constructed visibility cases (eval/env/visibility_cases.py) in the first home that has them."""
    home, grid = next(filter(None, map(case_home, range(3, 53))))
    with World(home, (*grid.nearest_free(home.receptacles[0].box[:2]), 0.0)) as world:
        yield constructed_cases(world, grid)


def _case(cases, start):
    return next(case for name, case in cases.items() if name.startswith(start))


def test_object_behind_a_wall_is_not_seen(cases):
    behind = _case(cases, "behind a wall")
    assert behind["distance"] <= 1.25 and behind["pixels"] == 0 and not behind["ray"] and not behind["visible"]
    control = _case(cases, "control: 0.2 m in front of the same wall")
    assert control["visible"]


def test_object_outside_the_field_of_view_is_not_seen(cases):
    beside = _case(cases, "out of the field of view")
    assert beside["distance"] <= 1.25 and beside["pixels"] == 0 and not beside["visible"]
    assert beside["ray"]  # nothing in between: only the field of view hides it


def test_every_constructed_case_gets_its_expected_answer(cases):
    assert len(cases) == 6 and {name: c["visible"] for name, c in cases.items()} == {
        name: c["expected"] for name, c in cases.items()
    }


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


def test_segmentation_does_not_depend_on_multisampling(scene, plain_frame):
    """The world's renderer has no MSAA (cheap RGB frames); visibility must be what a 4x MSAA context sees."""
    world, yaw, boxes = scene
    assert world.model.vis.quality.offsamples == 0
    world.model.vis.quality.offsamples = 4
    msaa = mujoco.Renderer(world.model, height=world.visibility.height, width=world.visibility.width)
    world.model.vis.quality.offsamples = 0
    try:
        for _ in _views(world, yaw, boxes, [(turn, -0.5) for turn in np.linspace(-0.6, 0.6, 5)]):
            ours = world.render("segmentation")
            plain = plain_frame(msaa, world.data, world.robot.camera, "segmentation")
            assert (ours >= 0).any() and np.array_equal(ours, plain)
    finally:
        msaa.close()


def test_segmentation_does_not_depend_on_the_ground_grid(scene, plain_frame):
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
            plain = plain_frame(fine, world.data, world.robot.camera, "segmentation")
            assert (ours >= 0).any() and np.array_equal(ours, plain)
    finally:
        fine.close()


def test_culled_lean_frames_equal_mujoco_renderer_frames(scene, plain_frame):
    """`CameraRenderer` skips geoms outside the view and reads pixels its own way: RGB and segmentation
    must equal a plain `mujoco.Renderer`'s, in views that cull many geoms and few."""
    world, yaw, boxes = scene
    plain = mujoco.Renderer(world.model, height=world.visibility.height, width=world.visibility.width)
    culled = []
    try:
        for _ in _views(world, yaw, boxes, ((0.0, -0.5), (1.2, -0.2), (2.5, 0.3), (-1.5, -1.0), (3.1, 0.0))):
            camera = world.robot.camera
            assert np.array_equal(world.render("rgb"), plain_frame(plain, world.data, camera, "rgb"))
            culled.append(world._renderer.culler.cull(world._renderer.scene, world.data))
            assert np.array_equal(world.render("segmentation"), plain_frame(plain, world.data, camera, "segmentation"))
    finally:
        plain.close()
    assert max(culled) > 10 and min(culled) < max(culled)  # the views did hide geoms, not all alike


def test_segmentation_is_rendered_once_a_state(scene):
    world, yaw, boxes = scene
    _reset(world, yaw, boxes)
    first = world.render("segmentation")
    assert world.render("segmentation") is first and not first.flags.writeable
    moved = boxes.copy()
    moved[0, :3] = [0.0, 0.0, -5.0]  # the object leaves the table: a new state, a new frame
    world.teleport_objects(moved)
    after = world.render("segmentation")
    assert after is not first and np.array_equal(after, world._renderer.segmentation(world.data))
    assert not np.array_equal(after, first)
    for _ in _views(world, yaw, boxes, [(0.4, -0.5)]):  # the robot turns: a new frame
        assert np.array_equal(world.render("segmentation"), world._renderer.segmentation(world.data))


def test_a_target_wholly_out_of_view_is_unseen_without_a_frame(scene, plain_frame):
    """`visible` renders no frame where every geom of the target lies outside the view; over a full turn
    of the base, with the head up, down and to the side, its answer is a plain renderer's pixel count's."""
    world, yaw, boxes = scene
    plain = mujoco.Renderer(world.model, height=world.visibility.height, width=world.visibility.width)
    geoms, skipped, rendered = world.object_geoms(0), 0, 0
    poses = [(turn, tilt) for turn in np.linspace(0.0, 2 * np.pi, 36, endpoint=False) for tilt in (-0.9, -0.5, 0.1)]
    try:
        for _ in _views(world, yaw, boxes, poses):
            pixels = int(np.isin(plain_frame(plain, world.data, world.robot.camera, "segmentation"), geoms).sum())
            out = bool(world._renderer.culler.outside(world.data, geoms).all())
            assert not out or pixels == 0
            assert world.visible(0) == (pixels >= world.visibility.min_pixels)
            skipped, rendered = skipped + out, rendered + (not out)
    finally:
        plain.close()
    assert skipped > 10 and rendered > 10  # both branches ran
