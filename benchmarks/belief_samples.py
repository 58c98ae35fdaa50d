"""How many FlowMaps samples a stable belief over receptacles needs: for queries of the ObjNav protocol,
two beliefs of n samples each (independent draws) and a reference of `--reference` samples; the table
gives the mean total variation between the two (run-to-run noise) and to the reference (error).

    python benchmarks/belief_samples.py --habit 2 --queries 40 [--reference 500]

Writes benchmarks/results/belief_samples.json.
"""

from __future__ import annotations

import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sim.dataset import home_path, load_home  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from harness import add_habit_option, write_result  # noqa: E402
from harness import parser as benchmark_parser

from eval.core.protocol import Belief, query_at  # noqa: E402
from eval.env.episodes import episode_specs  # noqa: E402
from eval.methods import CHECKPOINT_ROOTS, build_method  # noqa: E402

COUNTS = (25, 50, 100, 200)


def total_variation(a: Belief, b: Belief) -> float:
    pa, pb = dict(zip(a.receptacles.tolist(), a.mass)), dict(zip(b.receptacles.tolist(), b.mass))
    return 0.5 * sum(abs(pa.get(r, 0.0) - pb.get(r, 0.0)) for r in set(pa) | set(pb))


def main() -> None:
    parser = benchmark_parser(__doc__, out="belief_samples.json", data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--queries", type=int, default=40)
    parser.add_argument("--reference", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    method = build_method("flowmaps", args.habit, args.data, list(CHECKPOINT_ROOTS))
    specs = episode_specs(args.data, args.habit, 0)[:: max(1, 625 // args.queries)][: args.queries]
    noise, error = {n: [] for n in COUNTS}, {n: [] for n in COUNTS}
    for k, spec in enumerate(specs):
        record = load_home(home_path(args.data, spec.habit, "val", spec.home_seed))
        query = query_at(record.home, spec.habit, record.assignment, record.boxes, spec.target, spec.tau, spec.tau_f)
        rng = np.random.default_rng([1, k])
        reference = method.belief(query, rng, args.reference)
        for n in COUNTS:
            a, b = method.belief(query, rng, n), method.belief(query, rng, n)
            noise[n].append(total_variation(a, b))
            error[n].append(total_variation(a, reference))
    result = {
        "habit": args.habit,
        "queries": len(specs),
        "reference_samples": args.reference,
        "samples": {
            str(n): {"tv_between_two_draws": float(np.mean(noise[n])), "tv_to_reference": float(np.mean(error[n]))}
            for n in COUNTS
        },
    }
    write_result(args.out, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
