"""Constructed visibility cases: one object placed where `World.visible` must say yes or no.

In one home with a dining table and an interior wall: an object in plain view on the table (seen),
under the table top (not), beyond the 1.25 m distance (not), just outside the horizontal field of view
(not), 0.2 m behind a wall (not) and, as a control, 0.2 m in front of the same wall (seen). Each case
reports the render's pixel count, the ray answer, the distance and the visibility answer.
The visibility benchmark (benchmarks/visibility.py) reports them; the tests assert them.

    home, grid = next(filter(None, map(case_home, range(3, 53))))
    with World(home, (*grid.nearest_free(home.receptacles[0].box[:2]), 0.0)) as world:
        cases = constructed_cases(world, grid)
"""

from __future__ import annotations

import math

import sim  # noqa: F401
from sim.freespace import approach_points
from sim.homes import generate_home

import mujoco
import numpy as np

from eval.env.world import World
from robots.planner import OccupancyGrid

HIDDEN_Z = -5.0  # where objects that take no part in a case are parked, under the floor
CUBE = (0.1, 0.1, 0.1)


def place(world: World, k: int, box) -> None:
    """Object k at `box`, every other object parked under the floor."""
    boxes = np.zeros((len(world.home.objects), 6))
    boxes[:, 2], boxes[:, 3:] = HIDDEN_Z, 0.1
    boxes[k] = box
    world.teleport_objects(boxes)


def pose_robot(world: World, x: float, y: float, yaw: float, torso: float = 0.0, tilt: float = 0.0) -> None:
    world.robot.set_base_pose(world.data, x, y, yaw)
    world.robot.set_posture(world.data, torso, 0.0, tilt)
    mujoco.mj_forward(world.model, world.data)


def observe(world: World, k: int) -> dict:
    """Object k's pixel count, ray answer, horizontal distance and visibility answer."""
    return dict(
        pixels=world.target_pixels(k),
        ray=world.ray_reaches(k),
        distance=world.horizontal_distance(k),
        visible=world.visible(k),
    )


def wall_view(grid: OccupancyGrid, home) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A free stand facing an interior wall 0.7-0.9 m away over open floor:
    (stand, point on the wall's centre line, unit normal towards the stand, half thickness)."""
    for wall in home.walls:
        (x0, y0), (x1, y1) = wall.start, wall.end
        if wall.bottom != 0 or -1 in wall.rooms or math.hypot(x1 - x0, y1 - y0) < 1.2:
            continue
        middle = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        for normal in ([0.0, 1.0], [0.0, -1.0]) if y0 == y1 else ([1.0, 0.0], [-1.0, 0.0]):
            normal = np.array(normal)
            for depth in (0.7, 0.8, 0.9):
                stand = middle + normal * (wall.thickness / 2 + depth)
                face = middle + normal * (wall.thickness / 2 + 0.02)
                if grid.is_free(stand) and grid.segment_clear(stand, face, grid.obstacles):
                    return stand, middle, normal, wall.thickness / 2
    raise ValueError(f"home {home.seed} has no interior wall with open floor in front; pick another seed")


def case_home(seed: int) -> tuple | None:
    """(home, grid) when the home has a dining table with a free front and a wall to look at, else None."""
    home = generate_home(seed)
    grid = OccupancyGrid.from_home(home)
    tables = [r for r in home.receptacles if r.cls == "DiningTable"]
    if not any(grid.is_free(p) for r in tables for p in approach_points(r)):
        return None
    try:
        wall_view(grid, home)
    except ValueError:
        return None
    return home, grid


def constructed_cases(world: World, grid: OccupancyGrid) -> dict[str, dict]:
    """Case name -> dict(expected, pixels, ray, distance, visible), in a home that `case_home` accepted."""
    home, k = world.home, 0
    table = next(r for r in home.receptacles if r.cls == "DiningTable")
    stand = next(p for p in approach_points(table) if grid.is_free(p))
    towards = (np.array(table.box[:2]) - stand) / np.linalg.norm(np.array(table.box[:2]) - stand)
    yaw = math.atan2(towards[1], towards[0])
    on_table = np.array(table.box[:2]) - towards * 0.3
    top = table.surface[4]
    cases = {}

    def case(name: str, expected: bool, box, pose) -> None:
        pose_robot(world, *pose)
        place(world, k, box)
        cases[name] = dict(expected=expected, **observe(world, k))

    case("plain view (on the table, robot facing it)", True, [*on_table, top + 0.05, *CUBE], (*stand, yaw, 0.15, -0.5))
    case("under the table top", False, [*on_table, top - 0.1, *CUBE], (*stand, yaw, 0.15, -0.5))
    far = stand + towards * 1.6
    case("beyond the distance (1.6 m, in view)", False, [*far, top + 0.05, *CUBE], (*stand, yaw, 0.15, -0.3))
    beside = stand + 0.8 * np.array([math.cos(yaw + math.radians(40)), math.sin(yaw + math.radians(40))])
    case("out of the field of view (40 deg off axis, 0.8 m)", False, [*beside, 1.0, *CUBE], (*stand, yaw, 0.0, 0.0))
    wall_stand, middle, normal, half = wall_view(grid, home)
    wall_yaw = math.atan2(-normal[1], -normal[0])
    case(
        "behind a wall (0.2 m past it)", False, [*(middle - normal * (half + 0.2)), 1.0, *CUBE], (*wall_stand, wall_yaw)
    )
    case(
        "control: 0.2 m in front of the same wall",
        True,
        [*(middle + normal * (half + 0.2)), 1.0, *CUBE],
        (*wall_stand, wall_yaw),
    )
    return cases


def random_view(world: World, free: np.ndarray, rng: np.random.Generator) -> None:
    """Put the robot at a random free cell (`free` [N, 2]) within the visibility distance of a random object,
    facing it to within 0.5 rad, with a random torso lift and head tilt: the random views the render
    benchmarks time and compare."""
    k = int(rng.integers(len(world.object_bodies)))
    centre = world.object_boxes[k, :2]
    near = free[np.linalg.norm(free - centre, axis=1) <= world.visibility.distance]
    x, y = near[rng.integers(len(near))] if len(near) else free[rng.integers(len(free))]
    yaw = math.atan2(centre[1] - y, centre[0] - x) + rng.uniform(-0.5, 0.5)
    world.robot.set_base_pose(world.data, x, y, yaw)
    world.robot.set_posture(world.data, rng.uniform(0.0, 0.35), 0.0, rng.uniform(-0.9, 0.0))
    mujoco.mj_forward(world.model, world.data)
