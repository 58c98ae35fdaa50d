"""Where an ObjNav episode's time goes: one minival home's 25 episodes on one worker (one thread) under
cProfile, each function's own time (no overlaps) grouped by what it belongs to.

    python benchmarks/episode_profile.py [--habit 2] [--method flowmaps] [--home <seed>] [--no-mcap]

The first episode warms up (world built, checkpoint loaded) and is left out. Default home: the
minival home with the most rooms. Writes benchmarks/results/episode_profile.json and prints the table.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from harness import add_habit_option, write_result  # noqa: E402
from harness import parser as benchmark_parser

ROOT = Path(__file__).resolve().parents[1]

# (group, test on a pstats key (file, line, function)); the first that matches takes the function
GROUPS = (
    ("MuJoCo physics (mj_step)", lambda f, n: n == "<built-in method mujoco._functions.mj_step>"),
    ("rendering (MuJoCo and EGL)", lambda f, n: "mujoco._render" in n or f.endswith("sim/render.py")),
    ("FlowMaps sampling (torch)", lambda f, n: "torch" in f or "/flowmaps/" in f or "torch" in n),
    (
        "controller and robot (Python)",
        lambda f, n: f.endswith(
            ("robots/stepping.py", "robots/follower.py", "robots/scan.py", "robots/tiago.py", "robots/navigation.py")
        ),
    ),
    ("planner (paths, viewing poses)", lambda f, n: f.endswith("robots/planner.py") or "skimage" in f),
    ("logging (MCAP)", lambda f, n: "eval/logs/" in f or "/mcap" in f or "foxglove" in f),
    ("visibility and world", lambda f, n: f.endswith(("eval/env/world.py", "eval/env/belief_search.py"))),
    ("episode loop", lambda f, n: f.endswith(("eval/env/runner.py", "eval/env/search.py"))),
)


def group_of(key) -> str:
    file, _, name = key
    for group, test in GROUPS:
        if test(file, name):
            return group
    return "other (numpy, scipy, Python)"


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__, out="episode_profile.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--method", default="flowmaps")
    parser.add_argument("--home", type=int, help="a minival home's seed (default: the one with the most rooms)")
    parser.add_argument("--no-mcap", action="store_true")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from sim.dataset import home_path, load_home

    from eval import objnav
    from eval.env.episodes import episode_specs

    specs = episode_specs(args.data, args.habit, 0)
    homes = sorted({s.home_seed for s in specs})
    if args.home is None:
        rooms = {h: len(load_home(home_path(args.data, args.habit, "val", h)).home.rooms) for h in homes}
        args.home = max(homes, key=lambda h: (rooms[h], -h))
    if args.home not in homes:
        parser.error(f"home {args.home} is not a minival home of habit {args.habit}")
    specs = [s for s in specs if s.home_seed == args.home]
    config = objnav.ObjNavConfig(
        habit=args.habit,
        method=args.method,
        data=args.data,
        checkpoints=(ROOT / "checkpoints",),
        out=Path(tempfile.mkdtemp()),
        mcap=not args.no_mcap,
    )
    worker = objnav._Worker(config, args.data, config.checkpoints, {})
    objnav._run_spec(worker, specs[0])
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    rows = [objnav._run_spec(worker, spec) for spec in specs[1:]]
    profile.disable()
    seconds = time.perf_counter() - start
    stats = pstats.Stats(profile).stats
    own: dict[str, float] = {}
    for key, (_, _, tottime, _, _) in stats.items():
        own[group_of(key)] = own.get(group_of(key), 0.0) + tottime
    total = sum(own.values())
    steps = sum(r["steps"] for r in rows)
    mj_calls = next((v[1] for k, v in stats.items() if k[2] == "<built-in method mujoco._functions.mj_step>"), 0)
    result = {
        "habit": args.habit,
        "method": args.method,
        "home": args.home,
        "mcap": not args.no_mcap,
        "episodes": len(rows),
        "seconds": round(seconds, 2),
        "control_ticks": steps,
        "mj_step_calls": mj_calls,
        "ms_per_tick": round(1000 * seconds / max(steps, 1), 3),
        "share": {g: round(t / total, 4) for g, t in sorted(own.items(), key=lambda i: -i[1])},
    }
    write_result(args.out, result)
    print(
        f"{len(rows)} episodes of home {args.home} (habit {args.habit}, {args.method}): {seconds:.1f} s, "
        f"{steps} control ticks ({result['ms_per_tick']} ms a tick), {mj_calls} physics steps"
    )
    print("| part | share of the time |\n|---|---|")
    for group, share in result["share"].items():
        print(f"| {group} | {100 * share:.1f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
