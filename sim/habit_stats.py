"""Statistics of the habits over procedural homes: how long objects stay, how often they move.

    python -m sim.habit_stats --habit 1 --homes 20
    python -m sim.habit_stats --homes 50 --json outputs/habit_stats.json --plot outputs/habits.png

Per habit, over every object of every home (assignments from `sim.trajectory.sample_assignments`):
- dwell time (h): mean length of a stay, pooled over objects: sum of hours / sum of stays
  (a stay = a maximal run on one receptacle; moves + 1 per object);
- moves per day: receptacle changes per object per 24 h;
- location entropy (bits): of the share of the T hours spent on each receptacle, per object;
- moved within 24 h: the share of (object, hour tau) with a different receptacle at some hour in
  (tau, tau + 24];
- posterior modes at a horizon h: the mean number of receptacles holding >= 0.2 of the exact
  posterior p(receptacle at tau + h | scene at tau), over every object and MODE_TAUS hours tau.
`--plot` draws one object's receptacle hour by hour over two weeks under each habit.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim import habits
from sim.posterior import posterior
from sim.trajectory import sample_assignments

import numpy as np
from tqdm import tqdm

STATS = ("dwell_h", "moves_per_day", "entropy_bits", "moved_24h")
MODE_HORIZONS = (1, 6, 24, 168)  # hours: 1 h, 6 h, a day, a week
MODE_TAUS = 8  # hours tau per home, evenly spaced
MODE_MASS = 0.2  # a receptacle with at least this posterior mass counts as a mode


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
    window = cum[habits.HOURS_PER_DAY :] - cum[: -habits.HOURS_PER_DAY]
    return {
        "stays": moves.sum(axis=0) + 1.0,
        "moves_per_day": moves.sum(axis=0) * habits.HOURS_PER_DAY / (hours - 1),
        "entropy_bits": entropy,
        "moved_24h": (window > 0).mean(axis=0),
    }


def habit_statistics(homes, habit: int, seed: int = 0, modes: bool = False) -> dict[str, float]:
    """Mean of every statistic over all objects of `homes` under `habit` (one rollout per home);
    with `modes`, also the mean posterior mode count at each of MODE_HORIZONS (keys modes_<h>h)."""
    per_object = {name: [] for name in ("stays",) + STATS[1:]}
    mode_counts = {h: [] for h in MODE_HORIZONS}
    for home in homes:
        rng = np.random.default_rng([seed, home.seed, habit])
        assignment, _ = sample_assignments(home, habit, rng)
        for name, values in assignment_statistics(assignment[0]).items():
            per_object[name].append(values)
        if modes:
            for h, counts in posterior_modes(home, habit, assignment[0]).items():
                mode_counts[h].extend(counts)
    if not per_object["stays"]:
        raise ValueError("no homes given; pass at least one HomeSpec")
    stays = np.concatenate(per_object.pop("stays"))
    out = {"dwell_h": float(habits.T * len(stays) / stays.sum())}
    out.update({name: float(np.concatenate(values).mean()) for name, values in per_object.items()})
    if modes:
        out.update({f"modes_{h}h": float(np.mean(counts)) for h, counts in mode_counts.items()})
    return out


def posterior_modes(home, habit: int, assignment: np.ndarray) -> dict[int, list[int]]:
    """Per horizon h, the number of receptacles with >= MODE_MASS posterior mass, for every object at
    MODE_TAUS evenly spaced hours tau of `assignment` [T, N_obj]."""
    out = {}
    for h in MODE_HORIZONS:
        counts = []
        for tau in np.linspace(0, habits.T - 1 - h, MODE_TAUS).astype(int):
            for obj in home.objects:
                _, p = posterior(home, habit, obj.cls, assignment[tau], int(tau), int(tau + h))
                counts.append(int((p >= MODE_MASS).sum()))
        out[h] = counts
    return out


def plot_trajectories(home, object_cls: str, path: Path, days: int = 14, seed: int = 0) -> Path:
    """One object's receptacle hour by hour over `days` days under each habit (one panel a habit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    i = [o.cls for o in home.objects].index(object_cls)
    hours = days * habits.HOURS_PER_DAY
    fig, axes = plt.subplots(len(habits.HABITS), 1, figsize=(12, 2.4 * len(habits.HABITS)), sharex=True)
    for ax, habit in zip(np.atleast_1d(axes), sorted(habits.HABITS)):
        rng = np.random.default_rng([seed, home.seed, habit])
        assignment, _ = sample_assignments(home, habit, rng, hours=hours)
        where = assignment[0, :, i]
        visited = sorted(set(where.tolist()), key=lambda r: -int((where == r).sum()))
        row = {r: k for k, r in enumerate(visited)}
        ax.step(np.arange(hours) / habits.HOURS_PER_DAY, [row[r] for r in where], where="post", lw=1.2)
        ax.set_yticks(range(len(visited)))
        ax.set_yticklabels(
            [f"{home.receptacles[r].cls} {r} ({home.rooms[home.receptacles[r].room].type})" for r in visited],
            fontsize=7,
        )
        ax.set_ylim(len(visited) - 0.5, -0.5)
        for day in range(days + 1):
            ax.axvline(day, color="#dddddd", lw=0.6, zorder=0)
            if day < days and day % 7 >= 5:
                ax.axvspan(day, day + 1, color="#f3f3f3", zorder=-1)
        ax.set_title(f"habit {habit} ({habits.HABITS[habit].name})", fontsize=9, loc="left")
    np.atleast_1d(axes)[-1].set_xlabel("day (weekends shaded)")
    fig.suptitle(f"{object_cls} in home {home.seed}: receptacle hour by hour over {days} days", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def format_table(rows: dict[int, dict[str, float]]) -> str:
    modes = [h for h in MODE_HORIZONS if all(f"modes_{h}h" in s for s in rows.values())]
    header = f"{'habit':<14}{'dwell (h)':>11}{'moves/day':>11}{'entropy (bit)':>15}{'moved <24 h':>13}" + "".join(
        f"{f'modes {h} h':>12}" for h in modes
    )
    lines = [header, "-" * len(header)]
    for habit, s in rows.items():
        name = f"{habit} {habits.HABITS[habit].name}"
        lines.append(
            f"{name:<14}{s['dwell_h']:>11.1f}{s['moves_per_day']:>11.2f}{s['entropy_bits']:>15.2f}"
            f"{s['moved_24h']:>13.2f}" + "".join(f"{s[f'modes_{h}h']:>12.2f}" for h in modes)
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habit", type=int, choices=sorted(habits.HABITS), help="one habit (default: all three)")
    parser.add_argument("--homes", type=int, default=20, help="number of homes, seeds 0..N-1")
    parser.add_argument("--seed", type=int, default=0, help="seed of the habit rollouts")
    parser.add_argument("--json", type=Path, help="also write the table as JSON to this path")
    parser.add_argument("--no-modes", action="store_true", help="skip the posterior mode counts (the slow part)")
    parser.add_argument("--plot", type=Path, metavar="PNG", help="also draw one object's trajectory under each habit")
    parser.add_argument(
        "--object", default="CellPhone", help="object class for --plot (default CellPhone; the first home that has it)"
    )
    args = parser.parse_args(argv)
    if args.homes < 1:
        parser.error("--homes must be at least 1")
    from sim.homes import generate_home

    homes = [generate_home(seed) for seed in tqdm(range(args.homes), desc="homes", unit="home", leave=False)]
    plotted = next((home for home in homes if args.object in {o.cls for o in home.objects}), None)
    if args.plot is not None and plotted is None:
        parser.error(f"none of the {args.homes} homes has a {args.object!r}; pick another --object or more --homes")
    chosen = [args.habit] if args.habit is not None else sorted(habits.HABITS)
    rows = {
        habit: habit_statistics(homes, habit, args.seed, modes=not args.no_modes)
        for habit in tqdm(chosen, desc="habits", unit="habit", leave=False)
    }
    print(
        f"{args.homes} homes (seeds 0..{args.homes - 1}), T = {habits.T} h, rollout seed {args.seed}"
        + (
            ""
            if args.no_modes
            else f"; modes: receptacles with >= {MODE_MASS} of the posterior, {MODE_TAUS} hours tau a home"
        )
    )
    print(format_table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"homes": args.homes, "seed": args.seed, "habits": rows}, indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.plot is not None:
        print(f"wrote {plot_trajectories(plotted, args.object, args.plot, seed=args.seed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
