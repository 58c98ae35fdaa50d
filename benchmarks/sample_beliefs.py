"""How a belief over receptacles is made from a sampler's samples: the protocol's rule against smoothed ones,
scored on the rows of benchmarks/flowmaps_val.py (which keep, per query, the receptacle each sample rests on).

    python benchmarks/sample_beliefs.py --habit 2 [--rows outputs/flowmaps_val/habit2/checkpoints_habit2_cpu.jsonl]

Rules, each then floored as the protocols floor every belief (`eval.env.belief_search.floored`):
  shares        the samples' shares (the protocols' rule)
  uniform:a     (counts + a / n_c on each of the n_c compatible receptacles) / (n + a)
  freqprior:a   (counts + a * FreqPrior's belief) / (n + a)
The pseudo-count a is chosen on the first half of the homes (by log-loss) and reported on the second half,
paired per object against `shares` (mean difference and its standard error over objects).
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import sim  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from sim.dataset import home_path, load_home
from sim.homespec import fits_on_surface

import numpy as np
from harness import RESULTS, add_habit_option, write_result
from harness import parser as benchmark_parser

from eval.core import metrics
from eval.core.protocol import Belief, query_at
from eval.env.belief_search import floored
from eval.methods import build_method

PSEUDO_COUNTS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


def rule_beliefs(rule: str, alpha: float, counts: dict[int, int], prior: dict[int, float], compatible: list[int]):
    n = sum(counts.values())
    if rule == "shares":
        masses = {r: c / n for r, c in counts.items()}
    elif rule == "uniform":
        masses = {r: c / (n + alpha) for r, c in counts.items()}
        for r in compatible:
            masses[r] = masses.get(r, 0.0) + alpha / len(compatible) / (n + alpha)
    else:
        masses = {r: c / (n + alpha) for r, c in counts.items()}
        for r, p in prior.items():
            masses[r] = masses.get(r, 0.0) + alpha * p / (n + alpha)
    receptacles = np.array(sorted(masses))
    return Belief(receptacles, np.array([masses[r] for r in receptacles]))


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__, data=True)
    add_habit_option(parser, default=2)
    parser.add_argument("--rows", type=Path, help="flowmaps_val.py rows (default: the shipped model's of the habit)")
    parser.add_argument("--column", default="counts", help="counts (50 samples) or counts@2000")
    args = parser.parse_args(argv)
    path = args.rows or Path("outputs/flowmaps_val") / f"habit{args.habit}" / f"checkpoints_habit{args.habit}_cpu.jsonl"
    if not path.is_file():
        print(f"error: no rows at {path}; run benchmarks/flowmaps_val.py --habit {args.habit} first", file=sys.stderr)
        return 2
    rows = [r for r in map(json.loads, path.read_text().splitlines()) if args.column in r]
    prior_method = build_method("freqprior", args.habit, args.data)
    homes = sorted({r["home"] for r in rows})
    tune, report = set(homes[: len(homes) // 2]), set(homes[len(homes) // 2 :])
    scores: dict[tuple, dict] = defaultdict(dict)  # (rule, alpha) -> (home, object) -> [log-losses]
    top1: dict[tuple, dict] = defaultdict(dict)
    records = {}
    for r in rows:
        if r["home"] not in records:
            records[r["home"]] = load_home(home_path(args.data, args.habit, "val", r["home"]))
        record = records[r["home"]]
        home = record.home
        query = query_at(home, args.habit, record.assignment, record.boxes, r["object"], r["tau"], r["tau_f"])
        counts = {int(k): v for k, v in r[args.column].items()}
        receptacles, p = prior_method.receptacle_probabilities(query)
        prior = {int(a): float(b) for a, b in zip(receptacles, p) if b > 0}
        compatible = [x.index for x in home.receptacles if fits_on_surface(query.target_size, x.surface)]
        for rule, alphas in (("shares", (0.0,)), ("uniform", PSEUDO_COUNTS), ("freqprior", PSEUDO_COUNTS)):
            for alpha in alphas:
                masses = floored(home, rule_beliefs(rule, alpha, counts, prior, compatible), query.target_size)
                key = (r["home"], r["object"])
                scores[(rule, alpha)].setdefault(key, []).append(metrics.receptacle_log_loss(masses, r["receptacle"]))
                top1[(rule, alpha)].setdefault(key, []).append(float(max(masses, key=masses.get) == r["receptacle"]))

    def mean_over(table: dict, keep: set) -> dict:
        return {k: float(np.mean(v)) for k, v in table.items() if k[0] in keep}

    result = {"habit": args.habit, "rows": str(path), "column": args.column, "tune_homes": len(tune)}
    result["report_homes"] = len(report)
    tuned = {}
    for rule in ("uniform", "freqprior"):
        losses = {a: np.mean(list(mean_over(scores[(rule, a)], tune).values())) for a in PSEUDO_COUNTS}
        tuned[rule] = min(losses, key=losses.get)
        result[f"{rule}_tuning"] = {str(a): round(float(v), 4) for a, v in losses.items()}
    base = mean_over(scores[("shares", 0.0)], report)
    result["report"] = {"shares": {"logloss": float(np.mean(list(base.values())))}}
    result["report"]["shares"]["top1"] = float(np.mean(list(mean_over(top1[("shares", 0.0)], report).values())))
    for rule, alpha in tuned.items():
        values = mean_over(scores[(rule, alpha)], report)
        _, mean, se = metrics.paired_difference(values, base)
        result["report"][f"{rule}:{alpha}"] = {
            "logloss": float(np.mean(list(values.values()))),
            "top1": float(np.mean(list(mean_over(top1[(rule, alpha)], report).values()))),
            "minus_shares": {"mean": mean, "se": se, "objects": len(values)},
        }
    print(json.dumps(result, indent=1))
    write_result(RESULTS / f"sample_beliefs_habit{args.habit}_{args.column.replace('@', '_')}.json", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
