"""Procedural homes: `generate_home(seed) -> HomeSpec`, and a command to look at them.

python -m sim.homes --seed 7 --png home.png        # labelled plan beside a MuJoCo top-down render
python -m sim.homes --seed 7 --json home.json      # the HomeSpec itself
python -m sim.homes --check home.json              # validate a HomeSpec file
python -m sim.homes --stats 200                    # room counts, areas, sizes, timings
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from sim import catalog
from sim.floorplan import make_floorplan
from sim.freespace import reachable_receptacles
from sim.furniture import FloorState, door_zones, furnish_rooms, place_small_receptacles, to_receptacle
from sim.homespec import MAX_OBJECTS, MAX_TOKENS, DynamicObject, HomeSpec, HomeSpecError, is_compatible
from sim.raster import Raster, room_index_raster, wall_rect

import numpy as np

RESOLUTION = 0.05
MIN_OBJECTS = 3
# A scene is at most MAX_TOKENS = 32 tokens (receptacles + objects): floor furniture is capped so
# that, with plates/pots/boxes, a home keeps room for at least MIN_TOKEN_OBJECTS objects.
MIN_TOKEN_OBJECTS = 8
FLOOR_FURNITURE_BUDGET = 22


def generate_home(seed: int) -> HomeSpec:
    """A furnished home with its dynamic objects, a pure function of `seed`."""
    rng = np.random.default_rng(seed)
    while True:
        plan = make_floorplan(rng)
        home = HomeSpec(
            seed, plan.spec_name, plan.cell_size, plan.ceiling_height, plan.rooms, plan.walls, plan.doors, (), ()
        )
        home = _with_furniture(rng, home)
        home = dataclasses.replace(home, objects=_choose_objects(rng, home))
        if len(home.objects) >= MIN_OBJECTS:
            return home


def _floor_state(home: HomeSpec) -> FloorState:
    xs = [v for room in home.rooms for r in room.rects for v in (r[0], r[2])]
    ys = [v for room in home.rooms for r in room.rects for v in (r[1], r[3])]
    raster = Raster.covering(min(xs), min(ys), max(xs), max(ys), RESOLUTION)
    walls = np.zeros(raster.shape, dtype=bool)
    for wall in home.walls:
        if wall.bottom == 0:
            walls[raster.slices(wall_rect(wall))] = True
    kept_free = np.zeros(raster.shape, dtype=bool)
    for door in home.doors:
        for zone in door_zones(door):
            kept_free[raster.slices(zone)] = True
    return FloorState(raster, room_index_raster(home, raster), walls, np.zeros(raster.shape, dtype=bool), kept_free)


def _with_furniture(rng: np.random.Generator, home: HomeSpec) -> HomeSpec:
    """Furnish every room, drop pieces the robot cannot reach, then put plates/pots/boxes on top."""
    state = _floor_state(home)
    receptacles = []
    for room, pieces in zip(home.rooms, furnish_rooms(rng, state, home.rooms, home.walls, FLOOR_FURNITURE_BUDGET)):
        for cls, rect, height, facing, surface in pieces:
            receptacles.append(to_receptacle(len(receptacles), room.index, cls, rect, height, facing, surface))
    # Removing furniture only frees space, so a few rounds settle it.
    while True:
        candidate = dataclasses.replace(home, receptacles=tuple(receptacles))
        ok = reachable_receptacles(candidate)
        if ok.all():
            break
        receptacles = [
            dataclasses.replace(r, index=k) for k, r in enumerate(r for r, keep in zip(receptacles, ok) if keep)
        ]
    receptacles = place_small_receptacles(rng, home.rooms, receptacles, MAX_TOKENS - MIN_TOKEN_OBJECTS)
    return dataclasses.replace(home, receptacles=tuple(receptacles))


def _choose_objects(rng: np.random.Generator, home: HomeSpec) -> tuple[DynamicObject, ...]:
    """Up to 15 object classes (and no more than the tokens left after the receptacles), each with at
    least two compatible receptacles in this home."""
    candidates, weights = [], []
    for cls in catalog.OBJECT_CLASSES:
        median = catalog.OBJECT_SIZES[cls]
        size = tuple(round(float(v * rng.uniform(0.9, 1.1)), 4) for v in median)
        compatible = [r for r in home.receptacles if is_compatible(home, cls, size, r)]
        if len(compatible) >= 2:
            candidates.append(DynamicObject(cls, size))
            weights.append(sum(catalog.compatibility(cls, r.cls) for r in compatible))
    if not candidates:
        return ()
    n = min(MAX_OBJECTS, len(candidates), MAX_TOKENS - len(home.receptacles))
    p = np.array(weights) / sum(weights)
    chosen = sorted(rng.choice(len(candidates), size=n, replace=False, p=p))
    return tuple(candidates[k] for k in chosen)


def home_stats(seeds) -> dict:
    """Room counts, areas, receptacles and objects per home, and generation/compile times (ms)."""
    from sim.mjcf import compile_home

    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        home = generate_home(seed)
        t1 = time.perf_counter()
        compile_home(home)
        t2 = time.perf_counter()
        rows.append(
            (len(home.rooms), home.area, len(home.receptacles), len(home.objects), (t1 - t0) * 1e3, (t2 - t1) * 1e3)
        )
    a = np.array(rows, dtype=float)
    rooms, counts = np.unique(a[:, 0].astype(int), return_counts=True)
    return {
        "homes": len(rows),
        "rooms": {int(r): int(c) for r, c in zip(rooms, counts)},
        "area_m2": {
            "median": float(np.median(a[:, 1])),
            "p5": float(np.percentile(a[:, 1], 5)),
            "p95": float(np.percentile(a[:, 1], 95)),
            "mean": float(a[:, 1].mean()),
        },
        "receptacles_per_home": {
            "median": float(np.median(a[:, 2])),
            "min": int(a[:, 2].min()),
            "max": int(a[:, 2].max()),
        },
        "objects_per_home": {"median": float(np.median(a[:, 3])), "min": int(a[:, 3].min()), "max": int(a[:, 3].max())},
        "generate_ms": {"mean": float(a[:, 4].mean()), "p95": float(np.percentile(a[:, 4], 95))},
        "compile_ms": {"mean": float(a[:, 5].mean()), "p95": float(np.percentile(a[:, 5], 95))},
    }


def _print_stats(stats: dict) -> None:
    print(f"homes: {stats['homes']}")
    print("rooms per home: " + ", ".join(f"{r}: {c}" for r, c in stats["rooms"].items()))
    a = stats["area_m2"]
    print(f"area m2: median {a['median']:.1f}  5% {a['p5']:.1f}  95% {a['p95']:.1f}  mean {a['mean']:.1f}")
    r, o = stats["receptacles_per_home"], stats["objects_per_home"]
    print(f"receptacles per home: median {r['median']:.0f} (min {r['min']}, max {r['max']})")
    print(f"objects per home: median {o['median']:.0f} (min {o['min']}, max {o['max']})")
    g, c = stats["generate_ms"], stats["compile_ms"]
    print(
        f"generate ms: mean {g['mean']:.1f}  p95 {g['p95']:.1f};  compile ms: mean {c['mean']:.1f}  p95 {c['p95']:.1f}"
    )


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not the usage block
        self.exit(2, f"error: {message} (see --help)\n")


def main(argv=None) -> int:
    parser = _Parser(prog="python -m sim.homes", description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=7, help="home seed (default 7)")
    parser.add_argument("--png", type=Path, help="write the labelled plan beside a MuJoCo top-down render")
    parser.add_argument("--no-render", action="store_true", help="with --png: draw the plan only")
    parser.add_argument("--json", type=Path, help="write the HomeSpec JSON")
    parser.add_argument("--check", type=Path, metavar="FILE", help="validate a HomeSpec JSON file and exit")
    parser.add_argument("--stats", type=int, metavar="N", help="statistics over seeds 0..N-1")
    args = parser.parse_args(argv)
    if args.seed < 0:
        print(f"error: --seed must be a non-negative integer, got {args.seed}", file=sys.stderr)
        return 2
    if args.stats is not None and args.stats < 1:
        print(f"error: --stats must be a positive number of seeds, got {args.stats}", file=sys.stderr)
        return 2
    for option in ("json", "png"):
        out = getattr(args, option)
        if out is not None and out.is_dir():
            print(f"error: --{option} {out} is an existing folder; name a file", file=sys.stderr)
            return 2
    try:
        if args.check:
            home = HomeSpec.load(args.check)
            print(
                f"{args.check}: valid HomeSpec (seed {home.seed}, {len(home.rooms)} rooms, "
                f"{len(home.receptacles)} receptacles, {len(home.objects)} objects)"
            )
            return 0
        if args.stats:
            _print_stats(home_stats(range(args.stats)))
            return 0
        home = generate_home(args.seed)
        print(
            f"home {args.seed}: {home.room_spec}, {len(home.rooms)} rooms, {home.area:.1f} m2, "
            f"{len(home.receptacles)} receptacles, {len(home.objects)} objects"
        )
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            home.save(args.json)
            print(f"wrote {args.json}")
        if args.png:
            from sim.plot import save_home_figure
            from sim.trajectory import simulate

            # Objects where habit 1 puts them at hour 0 (the data set's trajectory draw for this home).
            boxes = simulate(home, 1, np.random.default_rng([1, home.seed])).boxes[0]
            args.png.parent.mkdir(parents=True, exist_ok=True)
            save_home_figure(home, args.png, object_boxes=boxes, render=not args.no_render)
            print(f"wrote {args.png} (objects at hour 0 of habit 1)")
    except HomeSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output that cannot be written (read-only, a file where a folder must be)
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"error: cannot write the output: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
