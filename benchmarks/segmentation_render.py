"""The suite's segmentation render against dm-control's, on the same frames: time per frame and the
visibility decisions each gives.

    python benchmarks/segmentation_render.py --habit 2 --homes 4 --views 100

For `--homes` val homes (objects at a random hour each), `--views` random views each (as
benchmarks/render_cost.py draws them: the robot on a free cell within the visibility distance of a
random object, turned towards it with a random yaw error, torso and head tilt), the head camera's
segmentation at the visibility resolution (160x120) by
- the suite: `World.render("segmentation")` (`sim.render.CameraRenderer`: view-frustum culling, a colour
  table built once a scene size);
- dm-control: `Physics.render(segmentation=True, camera_id=...)` on the environment's physics
  (`ObjNavPhysics`, the same model and data), which builds a `Camera` (and its scene) every call;
- dm-control with one `dm_control.mujoco.Camera` kept for the home and rendered every frame.
dm-control's (object id, object type) pixels are mapped to geom ids (-1 elsewhere), as the suite's are.
Reported: the median and mean time of a frame of each; differing pixels; differing visibility decisions
(every object within the distance: pixels >= min_pixels, `World.visible`'s rule) and differing
`World.in_view` answers (objects and receptacles with >= min_pixels at any distance). The three renders
of a view run in a rotating order. Writes benchmarks/results/segmentation_render.json.
"""

from __future__ import annotations

import json
import time

import sim  # noqa: F401  (MUJOCO_GL before mujoco)
from sim.dataset import MINIVAL_SIZE, home_path, load_home, split_seeds

import mujoco
import numpy as np
from dm_control.mujoco import Camera
from harness import add_habit_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

from eval.env.objnav_env import ObjNavPhysics
from eval.env.visibility_cases import random_view
from eval.env.world import World
from robots.planner import OccupancyGrid

RENDERERS = ("suite", "dm_control_physics_render", "dm_control_camera")


def geom_ids(labels: np.ndarray) -> np.ndarray:
    """dm-control's [H, W, 2] (object id, object type) segmentation as [H, W] geom ids, -1 elsewhere."""
    return np.where(labels[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), labels[..., 0], -1)


def decisions(world: World, segmentation: np.ndarray) -> tuple[list[bool], tuple[list[int], list[int]]]:
    """`World.visible`'s pixel rule for every object within the distance, and `World.in_view`."""
    seen = [
        world.target_pixels(k, segmentation) >= world.visibility.min_pixels
        for k in range(len(world.object_bodies))
        if world.horizontal_distance(k) <= world.visibility.distance
    ]
    return seen, world.in_view(segmentation)


def main() -> None:
    parser = benchmark_parser(__doc__, out="segmentation_render.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--homes", type=int, default=4)
    parser.add_argument("--views", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    times = {name: [] for name in RENDERERS}
    totals = {
        "views": 0,
        "pixels": 0,
        "differing_pixels": {name: 0 for name in RENDERERS[1:]},
        "visibility_decisions": 0,
        "differing_visibility_decisions": {name: 0 for name in RENDERERS[1:]},
        "in_view_answers": 0,
        "differing_in_view_answers": {name: 0 for name in RENDERERS[1:]},
    }
    for seed in tqdm(split_seeds("val", MINIVAL_SIZE)[: args.homes], desc="homes", unit="home"):
        record = load_home(home_path(args.data, args.habit, "val", seed))
        grid = OccupancyGrid.from_home(record.home)
        world = World(record.home, (0.0, 0.0, 0.0))
        physics = ObjNavPhysics.of_world(world)
        height, width, camera_id = world.visibility.height, world.visibility.width, world.robot.camera
        camera = Camera(physics, height, width, camera_id)
        renders = {
            "suite": lambda: world.render("segmentation"),
            "dm_control_physics_render": lambda: geom_ids(
                physics.render(height, width, camera_id=camera_id, segmentation=True)
            ),
            "dm_control_camera": lambda: geom_ids(camera.render(segmentation=True)),
        }
        for name in RENDERERS:  # warm-up: contexts, buffers, colour tables
            renders[name]()
        world.set_time(record, int(rng.integers(record.boxes.shape[0])))
        free = grid.raster.centres(np.argwhere(grid.components == grid.main_component))
        for view in range(args.views):
            random_view(world, free, rng)
            images = {}
            for name in np.roll(RENDERERS, view):
                started = time.perf_counter()
                images[name] = renders[name]()
                times[name].append(time.perf_counter() - started)
            ours = images["suite"]
            seen, in_view = decisions(world, ours)
            totals["views"] += 1
            totals["pixels"] += ours.size
            totals["visibility_decisions"] += len(seen)
            totals["in_view_answers"] += len(world.object_bodies) + len(world.receptacle_bodies)
            for name in RENDERERS[1:]:
                theirs_seen, theirs_in_view = decisions(world, images[name])
                totals["differing_pixels"][name] += int((images[name] != ours).sum())
                totals["differing_visibility_decisions"][name] += sum(a != b for a, b in zip(seen, theirs_seen))
                totals["differing_in_view_answers"][name] += sum(
                    len(set(a) ^ set(b)) for a, b in zip(in_view, theirs_in_view)
                )
        camera._scene.free()  # dm-control's own Physics.render frees its camera's scene the same way
        physics.free()
        world.close()
    result = {
        "command": f"python benchmarks/segmentation_render.py --habit {args.habit} --homes {args.homes} "
        f"--views {args.views} --seed {args.seed}",
        "date": time.strftime("%Y-%m-%d"),
        "resolution": [width, height],
        **totals,
        "frame_ms": {
            name: {"median": round(1e3 * float(np.median(t)), 3), "mean": round(1e3 * float(np.mean(t)), 3)}
            for name, t in times.items()
        },
    }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
