"""Acceptance benchmark of visibility: constructed cases, render vs ray agreement, speed.

    python benchmarks/visibility.py --pairs 1000 --seed 0

1. Constructed cases in one home (eval/env/visibility_cases.py), asserted: an object in plain view on
   a table (seen), behind a wall (not), under the table top (not), just outside the horizontal field of
   view (not), beyond the 1.25 m distance (not); each also reports its pixel count and the ray answer.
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

import json
import math
import time

import sim  # noqa: F401
from sim.homes import generate_home

import numpy as np
from harness import parser as benchmark_parser
from harness import write_result
from tqdm import tqdm

from eval.env.visibility_cases import CUBE, case_home, constructed_cases, observe, place, pose_robot
from eval.env.world import World
from robots.follower import PathFollower
from robots.planner import OccupancyGrid
from robots.stepping import advance_tick
from robots.tiago import CAMERA_FOVY_DEG, CAMERA_HFOV_DEG


def in_image(world: World, point: np.ndarray) -> bool:
    """Does a world point project inside the head camera's image (in front of it)?"""
    rotation = world.data.cam_xmat[world.robot.camera].reshape(3, 3)
    local = rotation.T @ (point - world.robot.camera_position(world.data))
    depth = -local[2]
    return bool(
        depth > 0.05
        and abs(local[0]) / depth <= math.tan(math.radians(CAMERA_HFOV_DEG) / 2)
        and abs(local[1]) / depth <= math.tan(math.radians(CAMERA_FOVY_DEG) / 2)
    )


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
            row = dict(
                home=seed,
                receptacle=rec.index,
                receptacle_cls=rec.cls,
                object=home.objects[k].cls,
                pose=[float(x), float(y), float(yaw)],
                **observe(world, k),
            )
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
    parser = benchmark_parser(__doc__, out="visibility.json")
    parser.add_argument("--pairs", type=int, default=1000)
    parser.add_argument("--homes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--case-home", type=int, default=3)
    parser.add_argument("--speed-ticks", type=int, default=2000)
    parser.add_argument("--speed-repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    home, grid = next(filter(None, map(case_home, range(args.case_home, args.case_home + 50))))
    with World(home, (*grid.nearest_free(home.receptacles[0].box[:2]), 0.0)) as world:
        cases = constructed_cases(world, grid)
        min_pixels = world.visibility.min_pixels
    for name, case in cases.items():
        print(
            f"{name:55s} pixels {case['pixels']:5d} ray {case['ray']!s:5s} d {case['distance']:.2f} m "
            f"visible {case['visible']!s:5s} expected {case['expected']}"
        )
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

    summary = dict(
        case_home=home.seed,
        cases=cases,
        cases_wrong=wrong,
        pairs=len(rows),
        seen_by_render=int(sum(r["render"] for r in rows)),
        seen_by_ray=int(sum(r["ray"] for r in rows)),
        agreement_percent=100.0 * agree,
        categories=categories,
        min_pixels=min_pixels,
        steps_per_second=speed,
        date=time.strftime("%Y-%m-%d"),
    )
    write_result(args.out, dict(summary=summary, pairs=rows))
    print(json.dumps({k: v for k, v in summary.items() if k != "cases"}, indent=1))
    print(f"results written to {args.out}")
    if wrong:
        raise SystemExit(f"constructed visibility cases wrong: {wrong}")


if __name__ == "__main__":
    main()
