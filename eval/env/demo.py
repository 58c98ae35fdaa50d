"""Drive the robot through a home to three receptacles, in MuJoCo physics, and draw what it did.

    python -m eval.env.demo --seed 3 [--out outputs/demo_3]

Three reachable floor receptacles are drawn with a Generator seeded by --seed; an object stands on
each one's top. Per receptacle: plan to its viewing pose, follow the path, turn to face it, tilt the
head onto its top, take the head-camera RGB frame (and the visibility answer for its object), then
scan. Writes demo.png (top-down plan with planned and executed paths, and the three frames) and
goal_<i>.png (each frame at full size).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import sim  # noqa: E402, F401
from sim.freespace import reachable_receptacles  # noqa: E402
from sim.homes import generate_home  # noqa: E402
from sim.plot import draw_plan  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from eval.env.world import VisibilityConfig, World  # noqa: E402
from robots.navigation import navigate, scan, turn_to  # noqa: E402
from robots.planner import OccupancyGrid  # noqa: E402
from robots.stepping import BaseCommand, HeadTarget, advance_tick  # noqa: E402
from robots.tiago import HEAD_TILT_RANGE  # noqa: E402

HEAD_SETTLE_TICKS = 5


def look_at(world: World, point: np.ndarray) -> None:
    """Tilt the head onto a point straight ahead and let the servos settle."""
    camera = world.robot.camera_position(world.data)
    tilt = math.atan2(point[2] - camera[2], float(np.hypot(*(point[:2] - camera[:2]))))
    head = HeadTarget(0.0, float(np.clip(tilt, *HEAD_TILT_RANGE)))
    for _ in range(HEAD_SETTLE_TICKS):
        advance_tick(world.model, world.data, world.robot, BaseCommand(), head)


def run(seed: int, out: Path) -> list[Path]:
    home = generate_home(seed)
    grid = OccupancyGrid.from_home(home)
    rng = np.random.default_rng(seed)
    floor = [r for r, ok in zip(home.receptacles, reachable_receptacles(home, grid)) if ok and r.parent == -1]
    if len(floor) < 3 or len(home.objects) < 3:
        raise ValueError(
            f"home {seed} has {len(floor)} reachable floor receptacles and {len(home.objects)} "
            "objects; the demo needs 3 of each, pick another --seed"
        )
    targets = [floor[i] for i in rng.choice(len(floor), 3, replace=False)]
    boxes = np.zeros((len(home.objects), 6))
    boxes[:, 2], boxes[:, 3:] = -5.0, 0.1
    for k, rec in enumerate(targets):
        size = home.objects[k].size
        boxes[k] = [rec.box[0], rec.box[1], rec.surface[4] + size[2] / 2, *size]
    start = grid.nearest_free(rng.choice(grid.raster.centres(np.argwhere(grid.components == grid.main_component))))
    world = World(home, (*start, 0.0), VisibilityConfig(width=320))
    world.teleport_objects(boxes)
    legs = []
    for k, rec in enumerate(targets):
        top = np.array([rec.box[0], rec.box[1], rec.surface[4]])
        pose = grid.viewing_pose(top, from_xy=world.robot.base_pose(world.data)[:2])
        nav = navigate(world.model, world.data, world.robot, grid, pose[:2])
        turn_to(world.model, world.data, world.robot, pose[2])
        look_at(world, boxes[k, :3])
        frame, seen = world.render("rgb"), world.visible(k)
        scanned = np.array(scan(world.model, world.data, world.robot))
        legs.append(dict(rec=rec, obj=home.objects[k].cls, nav=nav, frame=frame, seen=seen, scan=scanned))
        print(
            f"goal {k}: {rec.cls} #{rec.index}, planned {nav.planned_length:.2f} m, driven "
            f"{nav.follow.path_length:.2f} m in {nav.follow.ticks} ticks ({nav.follow.status.value}), "
            f"end error {nav.end_error:.2f} m, {home.objects[k].cls} seen: {seen}"
        )
    world.close()
    return save_figures(home, boxes, legs, out)


def save_figures(home, boxes: np.ndarray, legs: list[dict], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(16, 9))
    plan_ax = fig.add_axes([0.02, 0.05, 0.6, 0.9])
    draw_plan(plan_ax, home, labels=True)
    colours = ("#1f77b4", "#ff7f0e", "#9467bd")
    for i, (leg, colour) in enumerate(zip(legs, colours)):
        nav = leg["nav"]
        plan_ax.plot(*boxes[i, :2], "o", ms=5, color="#d62728", mec="white", zorder=7)
        plan_ax.text(boxes[i, 0] + 0.1, boxes[i, 1] - 0.25, leg["obj"], fontsize=7, color="#d62728", zorder=7)
        plan_ax.plot(*nav.planned.T, "--", color=colour, lw=1.2, zorder=6, label=f"planned {i}")
        plan_ax.plot(*nav.follow.poses[:, :2].T, "-", color=colour, lw=2.0, alpha=0.7, zorder=6, label=f"executed {i}")
        plan_ax.plot(*nav.follow.poses[-1, :2], "*", color=colour, ms=12, mec="black", zorder=7)
        plan_ax.text(*nav.follow.poses[-1, :2] + 0.15, str(i), color=colour, fontsize=11, weight="bold", zorder=7)
    plan_ax.plot(*legs[0]["nav"].follow.poses[0, :2], "s", color="black", ms=8, zorder=7, label="start")
    plan_ax.legend(loc="upper right", fontsize=7)
    plan_ax.set_title(f"home {home.seed}: planned (dashed) and executed (solid) base paths", fontsize=10)
    paths = []
    for i, leg in enumerate(legs):
        ax = fig.add_axes([0.64, 0.68 - i * 0.31, 0.34, 0.28])
        ax.imshow(leg["frame"])
        ax.set_axis_off()
        ax.set_title(f"{i}: {leg['rec'].cls} #{leg['rec'].index}, {leg['obj']} seen: {leg['seen']}", fontsize=9)
        path = out / f"goal_{i}.png"
        plt.imsave(path, leg["frame"])
        paths.append(path)
    figure = out / "demo.png"
    fig.savefig(figure, dpi=120)
    plt.close(fig)
    return [figure, *paths]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="default: outputs/demo_<seed>/")
    args = parser.parse_args()
    written = run(args.seed, args.out or Path("outputs") / f"demo_{args.seed}")
    print("wrote " + ", ".join(str(p) for p in written))


if __name__ == "__main__":
    main()
