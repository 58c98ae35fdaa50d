"""Cost of a head-camera frame on this renderer, and proof that its shortcuts change no pixel.

    python benchmarks/render_cost.py --habit 2 --homes 4 --views 100 [--old-grid 0.1]

For `--homes` val homes (objects at a random hour each), `--views` random views each: the robot on a
random free cell within the visibility distance of a random object, turned towards it with a random
yaw error, torso and head tilt. Each view is rendered, RGB and segmentation, by the world's renderer
(`sim.render.CameraRenderer`: the ground grid of `sim.mjcf.GROUND_GRID_M`, view-frustum culling, lean
reads) and by a plain `mujoco.Renderer` of the same model with the ground grid set to `--old-grid`
(the renderer before these changes); reported: differing pixels of each kind, views whose object
pixels differ, differing visibility decisions (every object within the distance, pixels >=
min_pixels), and the mean time of a frame of each kind over the views for both renderers.
Writes benchmarks/results/render_cost.json.
"""

from __future__ import annotations

import copy
import json
import time

import sim  # noqa: F401  (MUJOCO_GL before mujoco)
from sim.dataset import MINIVAL_SIZE, home_path, load_home, split_seeds
from sim.mjcf import GROUND_GRID_M

import mujoco
import numpy as np
from harness import add_habit_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

from eval.env.visibility_cases import random_view
from eval.env.world import World
from robots.planner import OccupancyGrid


def segmentation(renderer: mujoco.Renderer, world: World) -> np.ndarray:
    renderer.enable_segmentation_rendering()
    try:
        renderer.update_scene(world.data, camera=world.robot.camera)
        image = renderer.render()
    finally:
        renderer.disable_segmentation_rendering()
    return np.where(image[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), image[..., 0], -1)


def rgb(renderer: mujoco.Renderer, world: World) -> np.ndarray:
    renderer.update_scene(world.data, camera=world.robot.camera)
    return renderer.render().copy()


def main() -> None:
    parser = benchmark_parser(__doc__, out="render_cost.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--homes", type=int, default=4)
    parser.add_argument("--views", type=int, default=100)
    parser.add_argument("--old-grid", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    seeds = split_seeds("val", MINIVAL_SIZE)[: args.homes]
    totals = {
        "views": 0,
        "pixels": 0,
        "differing_pixels": 0,
        "differing_rgb_pixels": 0,
        "differing_rgb_pixels_from_culling": 0,
        "differing_rgb_pixels_from_grid": 0,
        "differing_rgb_pixels_from_grid_on_the_ground": 0,
        "differing_pixels_from_culling": 0,
        "views_with_differing_object_pixels": 0,
        "visibility_decisions": 0,
        "differing_visibility_decisions": 0,
    }
    times = {"segmentation_new": [], "segmentation_old": [], "rgb_new": [], "rgb_old": []}

    def timed(name, render):
        started = time.perf_counter()
        image = render()
        times[name].append(time.perf_counter() - started)
        return image

    for seed in tqdm(seeds, desc="homes", unit="home"):
        record = load_home(home_path(args.data, args.habit, "val", seed))
        grid = OccupancyGrid.from_home(record.home)
        world = World(record.home, (0.0, 0.0, 0.0))
        model = world.model
        ground = model.geom("ground").id
        old_model = copy.copy(model)
        old_model.geom_size[ground, 2] = args.old_grid
        old = mujoco.Renderer(old_model, height=world.visibility.height, width=world.visibility.width)
        plain = mujoco.Renderer(model, height=world.visibility.height, width=world.visibility.width)  # grid only
        object_geoms = [np.flatnonzero(model.geom_bodyid == body) for body in world.object_bodies]
        world.set_time(record, int(rng.integers(record.boxes.shape[0])))
        free = grid.raster.centres(np.argwhere(grid.components == grid.main_component))
        for _ in range(args.views):
            random_view(world, free, rng)
            ours, theirs = (
                timed("segmentation_new", lambda: world.render("segmentation")),
                timed("segmentation_old", lambda: segmentation(old, world)),
            )
            ours_rgb, theirs_rgb = (
                timed("rgb_new", lambda: world.render("rgb")),
                timed("rgb_old", lambda: rgb(old, world)),
            )
            totals["differing_rgb_pixels"] += int((ours_rgb != theirs_rgb).any(axis=-1).sum())
            plain_rgb = rgb(plain, world)
            totals["differing_rgb_pixels_from_culling"] += int((ours_rgb != plain_rgb).any(axis=-1).sum())
            grid_differs = (plain_rgb != theirs_rgb).any(axis=-1)
            totals["differing_rgb_pixels_from_grid"] += int(grid_differs.sum())
            totals["differing_rgb_pixels_from_grid_on_the_ground"] += int((ours[grid_differs] == ground).sum())
            totals["differing_pixels_from_culling"] += int((ours != segmentation(plain, world)).sum())
            totals["views"] += 1
            totals["pixels"] += ours.size
            totals["differing_pixels"] += int((ours != theirs).sum())
            objects = np.concatenate(object_geoms)
            totals["views_with_differing_object_pixels"] += int(
                not np.array_equal(np.isin(ours, objects), np.isin(theirs, objects))
            )
            for j, geoms in enumerate(object_geoms):
                if world.horizontal_distance(j) > world.visibility.distance:
                    continue
                seen = [int(np.isin(image, geoms).sum()) >= world.visibility.min_pixels for image in (ours, theirs)]
                totals["visibility_decisions"] += 1
                totals["differing_visibility_decisions"] += int(seen[0] != seen[1])
        old.close()
        plain.close()
        world.close()
    result = {
        "command": f"python benchmarks/render_cost.py --habit {args.habit} --homes {args.homes} "
        f"--views {args.views} --old-grid {args.old_grid:g}",
        "date": time.strftime("%Y-%m-%d"),
        "ground_grid_m": GROUND_GRID_M,
        "old_grid_m": args.old_grid,
        "mean_frame_ms": {
            f"{kind}_grid_{grid:g}": round(1000 * float(np.mean(times[f"{kind}_{age}"])), 3)
            for kind in ("rgb", "segmentation")
            for age, grid in (("new", GROUND_GRID_M), ("old", args.old_grid))
        },
        "note": "new = the world's CameraRenderer (ground grid, culling, lean reads); old = mujoco.Renderer, old grid",
        **totals,
    }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
