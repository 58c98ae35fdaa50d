"""The environment interface, measured: the scripted agent through `ObjNavEnvironment` against
`eval/objnav.py` on the protocol's first episodes (rows compared field by field), and environment steps
per second on one thread with and without the 160x120 RGB + depth observations.

    python benchmarks/objnav_env.py --habit 2 --episodes 25 [--speed-steps 2000] [--no-speed]

Writes benchmarks/results/objnav_env.json. Speed is only meaningful on an idle machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from harness import add_habit_option, cpu_model, parser, write_result  # noqa: E402

from eval.env.episodes import episode_specs  # noqa: E402
from eval.env.objnav_env import ObjNavEnvironment  # noqa: E402
from eval.env.scripted_agent import ScriptedAgent  # noqa: E402
from eval.methods import CHECKPOINT_ROOTS, build_method  # noqa: E402

FIELDS = ("found_depth", "steps", "path_length", "shortest_path", "failure", "goals_visited", "goals")


def equivalence(data: Path, habit: int, episodes: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [
                sys.executable,
                "eval/objnav.py",
                "--habit",
                str(habit),
                "--method",
                "freqprior",
                "--episodes",
                str(episodes),
                "--data",
                str(data),
                "--no-mcap",
                "--workers",
                "1",
                "--out",
                tmp,
            ],
            check=True,
            capture_output=True,
        )
        reference = {
            row["index"]: row for row in map(json.loads, (Path(tmp) / "episodes.jsonl").read_text().splitlines())
        }
    env = ObjNavEnvironment(data, habit, episodes=episode_specs(data, habit, 0, episodes), images=False)
    agent = ScriptedAgent(build_method("freqprior", habit, data, list(CHECKPOINT_ROOTS)))
    differing = []
    for spec in env.episodes:
        row = agent.run(env, spec).to_row()
        if any(row[f] != reference[spec.index][f] for f in FIELDS) or env.steps != row["steps"]:
            differing.append(spec.index)
    env.close()
    return {"episodes": len(reference), "fields": list(FIELDS), "rows_differing": differing}


def speed(data: Path, habit: int, steps: int, images: bool) -> float:
    env = ObjNavEnvironment(data, habit, episodes=episode_specs(data, habit, 0, 5), images=images)
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    env.reset()
    started = time.perf_counter()
    for _ in range(steps):
        env.step({name: rng.uniform(s.minimum, s.maximum) for name, s in spec.items()})
    seconds = time.perf_counter() - started
    env.close()
    return steps / seconds


def main() -> None:
    options = parser(__doc__, out="objnav_env.json", data=True)
    add_habit_option(options, default=2)
    options.add_argument("--episodes", type=int, default=25)
    options.add_argument("--speed-steps", type=int, default=2000)
    options.add_argument("--no-speed", action="store_true", help="only the row comparison")
    args = options.parse_args()
    result = {"habit": args.habit, "equivalence": equivalence(args.data, args.habit, args.episodes)}
    if not args.no_speed:
        result["steps_per_s"] = {
            "rgb_depth_160x120": round(speed(args.data, args.habit, args.speed_steps, True), 1),
            "no_images": round(speed(args.data, args.habit, args.speed_steps, False), 1),
        }
        result["machine"] = {"cpu": cpu_model(), "threads": 1}
    write_result(args.out, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
