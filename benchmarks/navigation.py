"""Acceptance benchmark of navigation: plan on the occupancy grid, follow in MuJoCo physics.

    python benchmarks/navigation.py --homes 50 --goals 10 --seed 0

Homes 0..H-1; per home G goals drawn with one explicit numpy Generator: a random free start pose
(main component, random yaw; the robot is teleported there at rest) and a random free goal in the
main component at least `--min-distance` m of geodesic away. Each goal is planned (the cost-map path,
string pulled), followed under a budget of 1000 ticks (0.2 s each) with replanning when stuck. Reached: the
base ends within 0.25 m of the goal or of the planner's end point. Reports the share reached, the
deepest robot contact penetration over all ticks, executed / planned length, and control ticks per
second (one process). The geodesic is the string-pulled shortest grid path (no comfort cost); the
8-connected grid distance is reported beside it. Writes benchmarks/results/navigation.json.
"""

from __future__ import annotations

import json
import time

import sim  # noqa: F401
from sim.homes import generate_home
from sim.mjcf import home_spec

import mujoco
import numpy as np
from harness import parser as benchmark_parser
from harness import write_result
from tqdm import tqdm

from robots.navigation import navigate
from robots.planner import OccupancyGrid
from robots.tiago import attach_robot


def draw_task(
    grid: OccupancyGrid, rng: np.random.Generator, min_distance: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """A start pose [x, y, yaw] and a goal (x, y) at least `min_distance` of geodesic apart."""
    cells = np.argwhere(grid.components == grid.main_component)
    while True:
        start, goal = grid.raster.centres(cells[rng.choice(len(cells), 2)])
        geodesic = grid.distance_field(start)[grid.raster.cell_of(goal)]
        if geodesic >= min_distance:
            return np.array([*start, rng.uniform(-np.pi, np.pi)]), goal, float(geodesic)


def main() -> None:
    parser = benchmark_parser(__doc__, out="navigation.json")
    parser.add_argument("--homes", type=int, default=50)
    parser.add_argument("--goals", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-ticks", type=int, default=1000)
    parser.add_argument("--min-distance", type=float, default=1.0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows, follow_time, ticks = [], 0.0, 0
    progress = tqdm(total=args.homes * args.goals, desc="goals")
    for seed in range(args.homes):
        home = generate_home(seed)
        grid = OccupancyGrid.from_home(home)
        spec = home_spec(home)
        names = attach_robot(spec, 0.0, 0.0, 0.0)
        model = spec.compile()
        data = mujoco.MjData(model)
        robot = names.bind(model)
        for goal_index in range(args.goals):
            start, goal, geodesic = draw_task(grid, rng, args.min_distance)
            mujoco.mj_resetData(model, data)
            robot.set_base_pose(data, *start)
            mujoco.mj_forward(model, data)
            t0 = time.perf_counter()
            nav = navigate(model, data, robot, grid, goal, max_ticks=args.max_ticks)
            follow_time += time.perf_counter() - t0
            ticks += nav.follow.ticks
            geodesic_path = grid.simplify(grid.shortest_path(start[:2], goal))
            rows.append(
                dict(
                    home=seed,
                    goal=goal_index,
                    start=start.tolist(),
                    target=goal.tolist(),
                    grid_geodesic=geodesic,
                    geodesic=float(np.linalg.norm(np.diff(geodesic_path, axis=0), axis=1).sum()),
                    planned_length=nav.planned_length,
                    executed_length=nav.follow.path_length,
                    ticks=nav.follow.ticks,
                    replans=nav.follow.replans,
                    status=nav.follow.status.value,
                    end_error=nav.end_error,
                    reached=nav.reached(),
                    max_penetration=nav.follow.max_penetration,
                )
            )
            progress.update()
    progress.close()
    reached = np.array([r["reached"] for r in rows])
    ratios = np.array([r["executed_length"] / r["planned_length"] for r in rows])
    summary = dict(
        homes=args.homes,
        goals_per_home=args.goals,
        seed=args.seed,
        max_ticks=args.max_ticks,
        runs=len(rows),
        reached_percent=100.0 * reached.mean(),
        max_penetration_m=max(r["max_penetration"] for r in rows),
        executed_over_planned_mean=float(ratios.mean()),
        executed_over_planned_median=float(np.median(ratios)),
        executed_over_planned_reached_mean=float(ratios[reached].mean()),
        executed_over_geodesic_mean=float(np.mean([r["executed_length"] / r["geodesic"] for r in rows])),
        planned_over_geodesic_mean=float(np.mean([r["planned_length"] / r["geodesic"] for r in rows])),
        grid_geodesic_over_geodesic_mean=float(np.mean([r["grid_geodesic"] / r["geodesic"] for r in rows])),
        ticks_total=ticks,
        ticks_per_second=ticks / follow_time,
        wall_s=follow_time,
        replans_total=int(sum(r["replans"] for r in rows)),
        statuses={s: sum(r["status"] == s for r in rows) for s in sorted({r["status"] for r in rows})},
        failures=[r for r in rows if not r["reached"]],
        date=time.strftime("%Y-%m-%d"),
    )
    write_result(args.out, dict(summary=summary, runs=rows))
    shown = {k: v for k, v in summary.items() if k != "failures"}
    print(json.dumps(shown, indent=1))
    print(f"{len(summary['failures'])} failures; results written to {args.out}")


if __name__ == "__main__":
    main()
