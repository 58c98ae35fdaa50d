"""MCAP logging overhead of ObjNav episodes, measured in one process on the same episodes.

    python benchmarks/logging_overhead.py --habit 1 [--method freqprior] [--homes 2] [--repeats 3]

Runs the protocol's episodes of the first `--homes` minival homes without a logger and with the
default logger (images every 25 ticks), alternating, `--repeats` times on one core, and reports the
fastest time of each and the overhead. Unlike comparing two full `eval/objnav.py` runs, the
process start, the model load and the worker pool are outside the measurement, and the two
variants see the same load. Writes benchmarks/results/logging_overhead_habit<h>_<method>_every<N>.json.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import home_path, load_home

import numpy as np
import torch
from harness import RESULTS, add_data_option, add_habit_option, add_out_option, write_result
from harness import parser as benchmark_parser

from eval.env.episodes import episode_specs
from eval.env.runner import EpisodeRunner
from eval.logs.writer import EpisodeLogger
from eval.methods import CHECKPOINT_ROOTS, build_method
from eval.objnav import DEFAULT_IMAGE_EVERY


def main() -> None:
    parser = benchmark_parser(__doc__)
    add_habit_option(parser, default=1)
    parser.add_argument("--method", default="freqprior")
    parser.add_argument("--homes", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--image-every", type=int, default=DEFAULT_IMAGE_EVERY)
    add_data_option(parser)
    add_out_option(
        parser, None, "the result file (default benchmarks/results/logging_overhead_habit<h>_<method>_every<n>.json)"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    specs = episode_specs(args.data, args.habit, 0)
    homes = sorted({s.home_seed for s in specs}, key=[s.home_seed for s in specs].index)[: args.homes]
    method = build_method(args.method, args.habit, args.data, list(CHECKPOINT_ROOTS))
    runners = {h: EpisodeRunner(load_home(home_path(args.data, args.habit, "val", h))) for h in homes}
    chosen = [s for s in specs if s.home_seed in runners]

    def run(folder: Path | None) -> float:
        started = time.perf_counter()
        for spec in chosen:
            rng = np.random.default_rng([0, spec.habit, spec.index])
            if folder is None:
                runners[spec.home_seed].run(spec, method, rng)
            else:
                with EpisodeLogger(
                    folder / f"episode_{spec.index:04d}.mcap", image_every=args.image_every, overwrite=True
                ) as logger:
                    runners[spec.home_seed].run(spec, method, rng, logger=logger)
        return time.perf_counter() - started

    times = {"without": [], "with": []}
    with tempfile.TemporaryDirectory() as tmp:
        run(None)  # warm-up: renderer contexts, cached viewing poses
        for _ in range(args.repeats):
            times["without"].append(run(None))
            times["with"].append(run(Path(tmp)))
        size = sum(f.stat().st_size for f in Path(tmp).glob("*.mcap"))
    best = {k: min(v) for k, v in times.items()}
    result = {
        "command": f"python benchmarks/logging_overhead.py --habit {args.habit} --method {args.method} "
        f"--homes {args.homes} --repeats {args.repeats} --image-every {args.image_every}",
        "date": time.strftime("%Y-%m-%d"),
        "episodes": len(chosen),
        "image_every": args.image_every,
        "seconds_without": round(best["without"], 2),
        "seconds_with": round(best["with"], 2),
        "overhead": round(best["with"] / best["without"] - 1, 3),
        "all_times": times,
        "mcap_bytes_per_episode": size // max(1, len(chosen)),
    }
    name = f"logging_overhead_habit{args.habit}_{args.method}_every{args.image_every}.json"
    write_result(args.out or RESULTS / name, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
