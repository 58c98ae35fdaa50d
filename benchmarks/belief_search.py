"""The belief search measured: every method with a belief, on the habits, under each planner, through
`eval/objnav.py --search belief` (625 episodes each, no MCAP). Each run's summary.json, with every
episode's found depth and SPL at the find (for paired comparisons between methods), goes to
benchmarks/results/objnav_belief_<planner>_habit<h>_<method>.json; runs whose file holds the
per-episode record are skipped, so the sweep resumes. Each lookahead run is also read by
benchmarks/evidence_misses.py (the evidence rule's measurements, results/evidence_misses.json).

    python benchmarks/belief_search.py --habits 2 --planners lookahead greedy [--workers 2]
    python benchmarks/belief_search.py --habits 1 --planners lookahead --point-miss 0.2   # a trial rule
    python benchmarks/belief_search.py --habits 2 --planners lookahead --methods flowmaps --spread 0.2

The trial rules write to benchmarks/results/trials/objnav_belief_<planner>_<rule>_habit<h>_<method>.json:
`--point-miss P` (a point of a top seen empty keeps P of its mass, instead of none; <rule> miss<P>),
`--spread S` (S of each top's mass on a grid over the top beside the method's own points: FlowMaps'
samples, and last_seen's exact last sighting on its first receptacle; <rule> spread<S>).

osg_sp and ceg_sp are not in the sweep: under the belief search their belief is FreqPrior's and the
shared planner replaces their own rules, so their rows would be FreqPrior's.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from harness import RESULTS, add_habits_option
from harness import parser as benchmark_parser

from eval.env.belief_search import POINT_MISS, SPREAD, EvidenceRule
from eval.results import result_files
from eval.results.runs import write_objnav_result

METHODS = result_files.table_methods("belief")


def result_path(planner: str, habit: int, method: str, rule: EvidenceRule = EvidenceRule()) -> Path:
    if rule.trial():
        return RESULTS / "trials" / f"objnav_belief_{planner}{rule.label()}_habit{habit}_{method}.json"
    return result_files.belief(RESULTS, planner, habit, method)


def measured(target: Path) -> bool:
    return target.is_file() and "per_episode" in json.loads(target.read_text())


def main() -> int:
    parser = benchmark_parser(__doc__, data=True)
    add_habits_option(parser)
    parser.add_argument("--planners", nargs="+", default=["lookahead", "greedy"])
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--point-miss",
        type=float,
        default=POINT_MISS,
        help=f"the share of its mass a point seen empty keeps (default {POINT_MISS:g}, the rule in use)",
    )
    parser.add_argument(
        "--spread",
        type=float,
        default=SPREAD,
        help=f"the share of a top's mass a method's own points leave to a grid over the top "
        f"(default {SPREAD:g}, the rule in use)",
    )
    parser.add_argument("--episodes", type=int, help="only the first N episodes (a quick look; not written to results)")
    args = parser.parse_args()
    rule = EvidenceRule(point_miss=args.point_miss, spread=args.spread)
    for planner in args.planners:
        for habit in args.habits:
            for method in args.methods:
                target = result_path(planner, habit, method, rule)
                if measured(target) and args.episodes is None:
                    continue
                with tempfile.TemporaryDirectory() as out:
                    command = [
                        sys.executable,
                        "eval/objnav.py",
                        "--habit",
                        str(habit),
                        "--method",
                        method,
                        "--search",
                        "belief",
                        "--planner",
                        planner,
                        "--no-mcap",
                        "--workers",
                        str(args.workers),
                        "--data",
                        str(args.data),
                        "--out",
                        out,
                    ]
                    command += ["--episodes", str(args.episodes)] if args.episodes else []
                    command += rule.options()
                    print(" ".join(command[1:]), flush=True)
                    run = subprocess.run(command, capture_output=True, text=True)
                    if run.returncode != 0:
                        print(run.stderr.strip().splitlines()[-1] if run.stderr.strip() else "failed", flush=True)
                        return run.returncode
                    print(
                        "\n".join(line for line in run.stdout.splitlines() if line.startswith(f"| {method}")),
                        flush=True,
                    )
                    if args.episodes is None:
                        write_objnav_result(target, Path(out))
                        if planner == "lookahead" and not rule.trial():
                            subprocess.run(
                                [
                                    sys.executable,
                                    str(Path(__file__).parent / "evidence_misses.py"),
                                    out,
                                    "--data",
                                    str(args.data),
                                ],
                                check=True,
                                capture_output=True,
                            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
