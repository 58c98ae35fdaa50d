"""The belief search measured: every method with a belief, on the habits, under each planner, through
`eval/objnav.py --search belief` (625 episodes each, no MCAP). Each run's summary.json is copied to
benchmarks/results/objnav_belief_<planner>_habit<h>_<method>.json; runs whose file exists are skipped,
so the sweep resumes.

    python benchmarks/belief_search.py --habits 2 --planners lookahead greedy [--workers 2]

osg_sp and ceg_sp are not in the sweep: under the belief search their belief is FreqPrior's and the
shared planner replaces their own rules, so their rows would be FreqPrior's.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

METHODS = ("flowmaps", "homer", "sgm", "freqprior", "last_seen", "oracle_posterior", "random")
RESULTS = Path(__file__).parent / "results"


def result_path(planner: str, habit: int, method: str) -> Path:
    return RESULTS / f"objnav_belief_{planner}_habit{habit}_{method}.json"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habits", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--planners", nargs="+", default=["lookahead", "greedy"])
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--episodes", type=int, help="only the first N episodes (a quick look; not written to results)")
    args = parser.parse_args()
    for planner in args.planners:
        for habit in args.habits:
            for method in args.methods:
                target = result_path(planner, habit, method)
                if target.is_file() and args.episodes is None:
                    continue
                with tempfile.TemporaryDirectory() as out:
                    command = [sys.executable, "eval/objnav.py", "--habit", str(habit), "--method", method,
                               "--search", "belief", "--planner", planner, "--no-mcap", "--workers",
                               str(args.workers), "--data", str(args.data), "--out", out]
                    command += ["--episodes", str(args.episodes)] if args.episodes else []
                    print(" ".join(command[1:]), flush=True)
                    run = subprocess.run(command, capture_output=True, text=True)
                    if run.returncode != 0:
                        print(run.stderr.strip().splitlines()[-1] if run.stderr.strip() else "failed", flush=True)
                        return run.returncode
                    print("\n".join(line for line in run.stdout.splitlines() if line.startswith(f"| {method}")),
                          flush=True)
                    if args.episodes is None:
                        shutil.copy(Path(out) / "summary.json", target)
    return 0


if __name__ == "__main__":
    sys.exit(main())
