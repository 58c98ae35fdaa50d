"""Acceptance benchmark of visibility: constructed cases, render vs ray agreement, speed.

    python benchmarks/visibility.py --pairs 1000 --seed 0

1. Constructed cases in one home, asserted: an object in plain view on a table (seen), behind a wall
   (not), under the table top (not), just outside the horizontal field of view (not), beyond the
   1.25 m distance (not); each also reports its pixel count and the ray answer.
2. Random (pose, object) pairs: an object on a random receptacle surface, the robot on a random free
   cell within the visibility distance, heading, torso and head tilt drawn so that the object's centre
   projects inside the image (a field-of-view test is the renderer's job; the ray check alone has none).
   Render answer: pixels >= min_pixels; ray answer: `World.ray_reaches`. Disagreements are categorised.
3. Environment steps per second, one process (best of --speed-repeats runs): a control tick driving
   along planned paths, with nothing more, a segmentation render + pixel count, or that and the ray
   check every tick.
Writes benchmarks/results/visibility.json.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import sim  # noqa: F401
import mujoco
from robots.controller import PathFollower, advance_tick
from robots.planner import OccupancyGrid
from sim.freespace import approach_points
from robots.tiago import CAMERA_FOVY_DEG, CAMERA_HFOV_DEG
from sim.homes import generate_home
from eval.env.world import World

HIDDEN_Z = -5.0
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


def in_image(world: World, point: np.ndarray) -> bool:
    """Does a world point project inside the head camera's image (in front of it)?"""
    rotation = world.data.cam_xmat[world.robot.camera].reshape(3, 3)
    local = rotation.T @ (point - world.robot.camera_position(world.data))
    depth = -local[2]
    return bool(depth > 0.05 and abs(local[0]) / depth <= math.tan(math.radians(CAMERA_HFOV_DEG) / 2)
                and abs(local[1]) / depth <= math.tan(math.radians(CAMERA_FOVY_DEG) / 2))


def observe(world: World, k: int) -> dict:
    return dict(pixels=world.target_pixels(k), ray=world.ray_reaches(k),
                distance=world.horizontal_distance(k), visible=world.visible(k))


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

    case("plain view (on the table, robot facing it)", True, [*on_table, top + 0.05, *CUBE],
         (*stand, yaw, 0.15, -0.5))
    case("under the table top", False, [*on_table, top - 0.1, *CUBE], (*stand, yaw, 0.15, -0.5))
    far = stand + towards * 1.6
    case("beyond the distance (1.6 m, in view)", False, [*far, top + 0.05, *CUBE], (*stand, yaw, 0.15, -0.3))
    beside = stand + 0.8 * np.array([math.cos(yaw + math.radians(40)), math.sin(yaw + math.radians(40))])
    case("out of the field of view (40 deg off axis, 0.8 m)", False, [*beside, 1.0, *CUBE], (*stand, yaw, 0.0, 0.0))
    wall_stand, middle, normal, half = wall_view(grid, home)
    wall_yaw = math.atan2(-normal[1], -normal[0])
    case("behind a wall (0.2 m past it)", False, [*(middle - normal * (half + 0.2)), 1.0, *CUBE],
         (*wall_stand, wall_yaw))
    case("control: 0.2 m in front of the same wall", True, [*(middle + normal * (half + 0.2)), 1.0, *CUBE],
         (*wall_stand, wall_yaw))
    return cases


def random_pairs(seeds: range, pairs: int, rng: np.random.Generator, min_pixels: int) -> list[dict]:
    rows = []
    per_home = math.ceil(pairs / len(seeds))
    progress = tqdm(total=pairs, desc="pairs")
    for seed in seeds:
        home = generate_home(seed)
        grid = OccupancyGrid.from_home(home)
        cells = grid.raster.centres(np.argwhere(grid.components == grid.main_component))
        world = World(home, (*cells[0], 0.0))
        done = 0
        while done < per_home and len(rows) < pairs:
            rec = home.receptacles[rng.integers(len(home.receptacles))]
            k = int(rng.integers(len(home.objects)))
            size = np.array(home.objects[k].size)
            x0, y0, x1, y1, z = rec.surface
            lo, hi = np.array([x0, y0]) + size[:2] / 2, np.array([x1, y1]) - size[:2] / 2
            if (hi < lo).any():
                continue
            centre = np.array([*rng.uniform(lo, hi), z + size[2] / 2])
            near = cells[np.linalg.norm(cells - centre[:2], axis=1) <= world.visibility.distance]
            if not len(near):
                continue
            x, y = near[rng.integers(len(near))]
            bearing = math.atan2(centre[1] - y, centre[0] - x)
            yaw = bearing + rng.uniform(-0.8, 0.8) * math.radians(CAMERA_HFOV_DEG) / 2
            pose_robot(world, x, y, yaw, float(rng.uniform(0.0, 0.35)), float(rng.uniform(-1.0, 0.3)))
            place(world, k, [*centre, *size])
            if not in_image(world, centre):
                continue
            row = dict(home=seed, receptacle=rec.index, receptacle_cls=rec.cls, object=home.objects[k].cls,
                       pose=[float(x), float(y), float(yaw)], **observe(world, k))
            row["render"] = row["pixels"] >= min_pixels
            row["category"] = categorise(row, min_pixels)
            rows.append(row)
            done += 1
            progress.update()
        world.close()
    progress.close()
    return rows


def categorise(row: dict, min_pixels: int) -> str:
    if row["render"] == row["ray"]:
        return "agree"
    if row["render"]:
        return "partly occluded: pixels in view, centre and all 8 corner rays blocked"
    if row["pixels"] > 0:
        return f"thin or mostly hidden: a ray reaches it, 0 < pixels < {min_pixels}"
    return "ray reaches it, no pixel: the reached point is outside the image, or a sub-pixel sliver"


SPEED_MODES = ("physics only", "segmentation render + pixel count", "render + pixel count + ray check")


def steps_per_second(seed: int, ticks: int, mode: str, rng: np.random.Generator) -> tuple[float, int, tuple]:
    """Control ticks per second along planned paths between random free cells; per tick, by `mode`
    (one of SPEED_MODES), nothing more, a segmentation render with the target's pixel count, or that
    and the ray check."""
    home = generate_home(seed)
    grid = OccupancyGrid.from_home(home)
    cells = grid.raster.centres(np.argwhere(grid.components == grid.main_component))
    world = World(home, (*cells[0], 0.0))
    place(world, 0, [*cells[len(cells) // 2], 0.8, *CUBE])
    follower, done = None, 0
    t0 = time.perf_counter()
    while done < ticks:
        pose = world.robot.base_pose(world.data)
        if follower is None or follower.status.value in ("arrived", "needs_replan"):
            follower = PathFollower(grid.plan(pose[:2], cells[rng.integers(len(cells))]))
        advance_tick(world.model, world.data, world.robot, follower.tick(pose))
        if mode != SPEED_MODES[0]:
            world.target_pixels(0)
        if mode == SPEED_MODES[2]:
            world.ray_reaches(0)
        done += 1
    rate = ticks / (time.perf_counter() - t0)
    shape = (world.visibility.width, world.visibility.height)
    ngeom = world.model.ngeom
    world.close()
    return rate, ngeom, shape


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=1000)
    parser.add_argument("--homes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--case-home", type=int, default=3)
    parser.add_argument("--speed-ticks", type=int, default=2000)
    parser.add_argument("--speed-repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "visibility.json")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    home, grid = next(filter(None, map(case_home, range(args.case_home, args.case_home + 50))))
    with World(home, (*grid.nearest_free(home.receptacles[0].box[:2]), 0.0)) as world:
        cases = constructed_cases(world, grid)
        min_pixels = world.visibility.min_pixels
    for name, case in cases.items():
        print(f"{name:55s} pixels {case['pixels']:5d} ray {case['ray']!s:5s} d {case['distance']:.2f} m "
              f"visible {case['visible']!s:5s} expected {case['expected']}")
    wrong = [name for name, case in cases.items() if case["visible"] != case["expected"]]

    rows = random_pairs(range(args.homes), args.pairs, rng, min_pixels)
    agree = np.mean([r["render"] == r["ray"] for r in rows])
    categories: dict[str, int] = {}
    for r in rows:
        categories[r["category"]] = categories.get(r["category"], 0) + 1

    speed, runs = {}, {}
    for mode in SPEED_MODES:  # best of --speed-repeats: other work on the machine only slows a run down
        measured = [steps_per_second(args.case_home, args.speed_ticks, mode, rng) for _ in range(args.speed_repeats)]
        runs[mode] = [rate for rate, _, _ in measured]
        speed[mode] = max(runs[mode])
        _, ngeom, (width, height) = measured[0]
    speed["all_runs"] = runs
    speed.update(ngeom=ngeom, resolution=f"{width}x{height}", home=args.case_home, ticks=args.speed_ticks)

    summary = dict(case_home=home.seed, cases=cases, cases_wrong=wrong, pairs=len(rows),
                   seen_by_render=int(sum(r["render"] for r in rows)), seen_by_ray=int(sum(r["ray"] for r in rows)),
                   agreement_percent=100.0 * agree, categories=categories, min_pixels=min_pixels,
                   steps_per_second=speed, python=platform.python_version(), machine=platform.machine(),
                   date=time.strftime("%Y-%m-%d"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(dict(summary=summary, pairs=rows), indent=1))
    print(json.dumps({k: v for k, v in summary.items() if k != "cases"}, indent=1))
    print(f"results written to {args.out}")
    if wrong:
        raise SystemExit(f"constructed visibility cases wrong: {wrong}")


if __name__ == "__main__":
    main()
