"""Statistics of the habits over procedural homes: how long objects stay, how often they move.

    python -m sim.habit_stats --habit 1 --homes 20
    python -m sim.habit_stats --homes 50 --json outputs/habit_stats.json     # all three habits

Per habit, over every object of every home (assignments from `sim.habits.sample_assignments`):
- dwell time (h): mean length of a stay, pooled over objects: sum of hours / sum of stays
  (a stay = a maximal run on one receptacle; moves + 1 per object);
- moves per day: receptacle changes per object per 24 h;
- location entropy (bits): of the share of the T hours spent on each receptacle, per object;
- moved within 24 h: the share of (object, hour tau) with a different receptacle at some hour in
  (tau, tau + 24].
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from sim import habits

STATS = ("dwell_h", "moves_per_day", "entropy_bits", "moved_24h")


def assignment_statistics(assignment: np.ndarray) -> dict[str, np.ndarray]:
    """Per-object statistics of one assignment [T, N_obj]; each value is an array [N_obj].

    "stays" counts the maximal runs on one receptacle; the dwell time is hours / stays, pooled.
    """
    assignment = np.asarray(assignment)
    hours, n_obj = assignment.shape
    if hours <= habits.HOURS_PER_DAY:
        raise ValueError(f"need more than {habits.HOURS_PER_DAY} hours to measure moves within 24 h, got {hours}")
    moves = assignment[1:] != assignment[:-1]  # [T-1, N]
    entropy = np.zeros(n_obj)
    for i in range(n_obj):
        _, counts = np.unique(assignment[:, i], return_counts=True)
        p = counts / hours
        entropy[i] = -(p * np.log2(p)).sum()
    # Moves in (tau, tau + 24] for every tau with a full window, from cumulative move counts.
    cum = np.concatenate([np.zeros((1, n_obj)), np.cumsum(moves, axis=0)])
    window = cum[habits.HOURS_PER_DAY:] - cum[:-habits.HOURS_PER_DAY]
    return {
        "stays": moves.sum(axis=0) + 1.0,
        "moves_per_day": moves.sum(axis=0) * habits.HOURS_PER_DAY / (hours - 1),
        "entropy_bits": entropy,
        "moved_24h": (window > 0).mean(axis=0),
    }


def habit_statistics(homes, habit: int, seed: int = 0) -> dict[str, float]:
    """Mean of every statistic over all objects of `homes` under `habit` (one rollout per home)."""
    per_object = {name: [] for name in ("stays",) + STATS[1:]}
    for home in homes:
        rng = np.random.default_rng([seed, home.seed, habit])
        assignment, _ = habits.sample_assignments(home, habit, rng)
        for name, values in assignment_statistics(assignment[0]).items():
            per_object[name].append(values)
    if not per_object["stays"]:
        raise ValueError("no homes given; pass at least one HomeSpec")
    stays = np.concatenate(per_object.pop("stays"))
    out = {"dwell_h": float(habits.T * len(stays) / stays.sum())}
    out.update({name: float(np.concatenate(values).mean()) for name, values in per_object.items()})
    return out


def format_table(rows: dict[int, dict[str, float]]) -> str:
    header = f"{'habit':<14}{'dwell (h)':>11}{'moves/day':>11}{'entropy (bit)':>15}{'moved <24 h':>13}"
    lines = [header, "-" * len(header)]
    for habit, s in rows.items():
        name = f"{habit} {habits.HABITS[habit].name}"
        lines.append(f"{name:<14}{s['dwell_h']:>11.1f}{s['moves_per_day']:>11.2f}{s['entropy_bits']:>15.2f}"
                     f"{s['moved_24h']:>13.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habit", type=int, choices=sorted(habits.HABITS), help="one habit (default: all three)")
    parser.add_argument("--homes", type=int, default=20, help="number of homes, seeds 0..N-1")
    parser.add_argument("--seed", type=int, default=0, help="seed of the habit rollouts")
    parser.add_argument("--json", type=Path, help="also write the table as JSON to this path")
    args = parser.parse_args(argv)
    if args.homes < 1:
        parser.error("--homes must be at least 1")
    from sim.homes import generate_home

    homes = [generate_home(seed) for seed in range(args.homes)]
    chosen = [args.habit] if args.habit is not None else sorted(habits.HABITS)
    rows = {habit: habit_statistics(homes, habit, args.seed) for habit in chosen}
    print(f"{args.homes} homes (seeds 0..{args.homes - 1}), T = {habits.T} h, rollout seed {args.seed}")
    print(format_table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"homes": args.homes, "seed": args.seed, "habits": rows}, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
