"""Acceptance benchmark of the habits and the data set (issue: habits, trajectories, data set).

    python benchmarks/habits.py [--data data]

Per habit, on the 25 minival homes (trajectories exactly as `python -m sim.dataset` stores them):
- habit statistics (dwell time, moves per day, location entropy, share moved within 24 h);
- signal to learn: top-1 receptacle accuracy of the exact OraclePosterior vs the FreqPrior table
  (class argmax of P(r | l_q) over the classes present, an instance uniformly: its expected hit
  rate), per horizon tau_f - tau, and multimodality (share of queries with >= 2 receptacles of
  posterior mass >= 0.2);
- placement: every object at every hour lies on its receptacle's top surface, no two overlap.
Writes benchmarks/results/habits.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from sim import catalog
from sim.dataset import load_freq_prior, load_minival, trajectory_rng
from sim.habit_stats import habit_statistics
from sim.habits import T
from sim.homes import generate_home
from sim.posterior import posterior
from sim.trajectory import simulate

import numpy as np
from harness import add_habits_option, write_result
from harness import parser as benchmark_parser
from tqdm import tqdm

HORIZONS = (1, 6, 24, 72, 168, 336)
TAUS_PER_HORIZON = 12


def freq_prior_hit(home, table: np.ndarray, object_cls: str, true_rec: int) -> float:
    """Expected top-1 hit of FreqPrior: the most likely class present in the home, one instance at random."""
    classes = np.array([catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles])
    row = table[catalog.OBJECT_ID[object_cls]]
    present = np.unique(classes)
    best = present[np.argmax(row[present])]
    return float(classes[true_rec] == best) / int((classes == best).sum())


def placement_violations(home, trajectory) -> int:
    """Hours x objects off their surface, plus overlapping pairs on one surface."""
    bad = 0
    recs = home.receptacles
    surfaces = np.array([r.surface for r in recs])
    for tau in range(T):
        boxes, where = trajectory.boxes[tau], trajectory.assignment[tau]
        s = surfaces[where]
        lo, hi = boxes[:, :2] - boxes[:, 3:5] / 2, boxes[:, :2] + boxes[:, 3:5] / 2
        on = (lo >= s[:, :2] - 1e-4).all(1) & (hi <= s[:, 2:4] + 1e-4).all(1)
        on &= np.abs(boxes[:, 2] - boxes[:, 5] / 2 - s[:, 4]) < 1e-4
        bad += int((~on).sum())
        for rec in np.unique(where):
            idx = np.flatnonzero(where == rec)
            for a in range(len(idx)):
                for b in range(a + 1, len(idx)):
                    i, j = idx[a], idx[b]
                    if (np.abs(boxes[i, :2] - boxes[j, :2]) < (boxes[i, 3:5] + boxes[j, 3:5]) / 2 - 1e-6).all():
                        bad += 1
    return bad


def evaluate_habit(habit: int, data: Path) -> dict:
    seeds = load_minival(data, habit)
    table = load_freq_prior(data, habit)
    homes = [generate_home(seed) for seed in seeds]
    per_horizon = {h: {"oracle": [], "freq": [], "multimodal": []} for h in HORIZONS}
    violations = 0
    for home in tqdm(homes, desc=f"habit {habit} minival"):
        trajectory = simulate(home, habit, trajectory_rng(habit, home.seed))
        violations += placement_violations(home, trajectory)
        for h in HORIZONS:
            for tau in np.linspace(0, T - 1 - h, TAUS_PER_HORIZON).astype(int):
                scene = trajectory.assignment[tau]
                for j, obj in enumerate(home.objects):
                    candidates, p = posterior(home, habit, obj.cls, scene, int(tau), int(tau + h))
                    truth = int(trajectory.assignment[tau + h, j])
                    per_horizon[h]["oracle"].append(float(candidates[np.argmax(p)] == truth))
                    per_horizon[h]["freq"].append(freq_prior_hit(home, table, obj.cls, truth))
                    per_horizon[h]["multimodal"].append(float((p >= 0.2).sum() >= 2))
    stats = habit_statistics(homes, habit)
    return {
        "statistics": {k: round(float(v), 3) for k, v in stats.items()},
        "top1": {
            str(h): {
                "oracle_posterior": round(float(np.mean(v["oracle"])), 3),
                "freq_prior": round(float(np.mean(v["freq"])), 3),
                "multimodal_share": round(float(np.mean(v["multimodal"])), 3),
                "queries": len(v["oracle"]),
            }
            for h, v in per_horizon.items()
        },
        "placement_violations": violations,
        "placement_checks": len(homes) * T,
    }


def main() -> None:
    parser = benchmark_parser(__doc__, out="habits.json", data=True)
    add_habits_option(parser)
    args = parser.parse_args()
    habits = args.habits
    started = time.perf_counter()
    result = {
        "command": "python benchmarks/habits.py",
        "date": time.strftime("%Y-%m-%d"),
        "habits": {str(h): evaluate_habit(h, args.data) for h in habits},
    }
    result["seconds"] = round(time.perf_counter() - started, 1)
    write_result(args.out, result)
    print(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
