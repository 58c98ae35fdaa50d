"""Runs compared unit by unit: paired differences to the first run, their intervals over homes, verdicts.

    python -m eval.compare RUN_A RUN_B [RUN_C ...] [--plot PATH] [--resamples 2000] [--seed 0]

RUN: a run's output folder (eval/objnav.py's, eval/distributional.py's) or a file in it (summary.json,
run.json, episodes.jsonl, rows.jsonl); a distributional run of several methods names one after a colon,
`outputs/distributional/D:freqprior`. Or a result file of benchmarks/results that holds its units (the test
split's: `objnav_habit2_homer_test.json`, `distributional_habit2_test.json:freqprior`), paired with another
result file (its episodes are keyed by index, not by target and times). ObjNav runs are paired episode
by episode (habit, split, home, target, tau, tau_f), distributional runs object by object (habit, split,
home, object); a row without a split is a minival one. Runs of another protocol, habit or split, or of
other episodes or objects, are refused in one line (exit 2).

For each metric: every run's mean and, for B, C, ... the paired difference to A (B - A) with its 95 %
interval (eval.core.bootstrap: homes resampled with all their units, the same resamples for every
metric). The verdict: better or worse when the interval excludes 0, in the metric's direction (higher
SR, SPL, Rec@1, coverage; lower minFDE, TV, JS, log-loss, Brier, path and steps), else not
distinguishable at 95 %. The figure (--plot, default outputs/compare/<A>_vs_<B>_<date-time>.png): the
runs' SR@K curves (K = 1..10; minFDE@K for the distributional protocol) with their bands, beside each
difference to A with its band.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from eval.cli import CommandParser, bounded_int, output_error
from eval.core import bootstrap, metrics
from eval.core.comparison import PROTOCOLS, CompareError, Comparison, Run, compare, object_run, record_run, verdict
from eval.core.protocol import MINIVAL_HOMES
from eval.core.records import DEFAULT_SPLIT
from eval.core.tables import BELIEF_COLUMNS, DISTRIBUTIONAL_COLUMNS, OBJNAV_COLUMNS, markdown_table, with_interval

ROWS_FILES = {"episodes.jsonl": "objnav", "rows.jsonl": "distributional"}
# The metric each protocol's curve draws, by K: SR@K over the goals; minFDE with the first K samples.
CURVES = {
    "objnav": {k: f"SR@{k}" for k in range(1, 11)},
    "distributional": {1: "minFDE@1", 5: "minFDE@5", 10: "minFDE@10", 50: "minFDE"},
}
_PERCENT = ("SR@", "mSR", "SPL@", "mSPL")  # shares, shown in % (differences in points)
# Under this many homes a habit the percentile bootstrap's intervals are too narrow (few clusters): warned.
FEW_HOMES = 10


def _rows(path: Path) -> list[dict]:
    try:
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except (OSError, ValueError) as exc:
        raise CompareError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None


def _record(folder: Path, name: str) -> dict:
    path = folder / name
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        return {}


def _objnav_units(rows: list[dict], split: str) -> tuple[str, dict]:
    keys = [(r["habit"], r.get("split", split), r["home_seed"], r["target"], r["tau"], r["tau_f"]) for r in rows]
    columns = metrics.episode_columns(metrics.outcomes_of(rows), depths=CURVES["objnav"])
    return rows[0]["method"], {key: {c: float(v[i]) for c, v in columns.items()} for i, key in enumerate(keys)}


def _distributional_units(rows: list[dict], split: str) -> dict:
    keys = [(r["habit"], r.get("split", split), r["home"], r["object"]) for r in rows]
    names = [c for c in DISTRIBUTIONAL_COLUMNS + BELIEF_COLUMNS if all(c in r for r in rows)]
    return {key: {c: float(r[c]) for c in names} for key, r in zip(keys, rows)}


def _result_run(path: Path, method: str | None) -> Run | None:
    """The run a result file of benchmarks/results holds (`python -m eval.results.make`'s): an ObjNav file's
    episodes (`per_episode`), or a distributional file's objects of `method` (`per_object`); None where
    `path` is no such file."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict):
        return None
    if "per_episode" in record:
        if method is not None:
            raise CompareError(f"{path}: an ObjNav result holds one method; drop ':{method}'")
        if "home_seed" not in record["per_episode"]:
            raise CompareError(f"{path} holds no homes of its episodes; compare the run's output folder instead")
        return record_run(record)
    if "per_object" in record:
        objects = record["per_object"]
        if method is None and len(objects) > 1:
            raise CompareError(f"{path} holds the methods {', '.join(objects)}; name one: {path}:{next(iter(objects))}")
        label = method or next(iter(objects))
        if label not in objects:
            raise CompareError(f"{path} holds no objects of {label!r}; it holds {', '.join(objects)}")
        return object_run(objects[label], record["habits"][0], record.get("split", DEFAULT_SPLIT), label)
    return None


def read_run(spec: str) -> Run:
    """The run `spec` names: a folder, a file in it, a distributional folder with `:METHOD`, or a result file
    of benchmarks/results (a distributional one with `:METHOD`)."""
    path, method = Path(spec), None
    if not path.exists() and ":" in spec:
        path, method = Path(spec.rpartition(":")[0]), spec.rpartition(":")[2]
    folder = path if path.is_dir() else path.parent
    if not path.exists():
        raise CompareError(f"{path} does not exist; give a run's output folder")
    if path.is_file() and path.suffix == ".json" and path.name not in ("summary.json", "run.json"):
        if (result := _result_run(path, method)) is not None:
            return result
    found = [name for name in ROWS_FILES if (folder / name).is_file()]
    if not found:
        raise CompareError(
            f"{path} holds no per-unit rows (episodes.jsonl or rows.jsonl beside it); give the output folder of "
            "an eval/objnav.py or eval/distributional.py run"
        )
    rows_file, protocol = folder / found[0], ROWS_FILES[found[0]]
    rows = _rows(rows_file)
    if not rows:
        raise CompareError(f"{rows_file} holds no rows")
    config = _record(folder, "run.json").get("config") or _record(folder, "summary.json").get("config") or {}
    split = config.get("split", DEFAULT_SPLIT)
    try:
        if protocol == "objnav":
            if method is not None:
                raise CompareError(f"{spec}: an ObjNav run holds one method; drop ':{method}'")
            label, units = _objnav_units(rows, split)
        else:
            methods = list(dict.fromkeys(r["method"] for r in rows))
            if method is None and len(methods) > 1:
                raise CompareError(f"{folder} holds the methods {', '.join(methods)}; name one: {folder}:{methods[0]}")
            label = method or methods[0]
            if label not in methods:
                raise CompareError(f"{folder} holds no rows of {label!r}; it holds {', '.join(methods)}")
            rows = [r for r in rows if r["method"] == label]
            units = _distributional_units(rows, split)
    except CompareError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise CompareError(f"{rows_file} is not a run's rows ({type(exc).__name__}: {exc})") from None
    if len(units) != len(rows):
        raise CompareError(f"{rows_file} holds the same unit twice; it mixes runs (rerun into a new --out)")
    return Run(label, folder, protocol, units, {key: (key[0], key[2]) for key in units})


def _cell(metric: str, value: float, bounds, signed: bool = False) -> str:
    percent = metric.startswith(_PERCENT)
    digits = 1 if percent or metric in ("path_length_m", "steps") else 3
    return with_interval(value, bounds, 100 if percent else 1, digits, signed)


def table(result: Comparison) -> str:
    """The comparison as markdown: a title line, then one row a metric (the table's columns in order)."""
    first, runs = result.runs[0], result.runs
    shown = OBJNAV_COLUMNS if first.protocol == "objnav" else DISTRIBUTIONAL_COLUMNS + BELIEF_COLUMNS
    header = ["metric", first.label]
    for run in runs[1:]:
        header += [run.label, f"{run.label} - {first.label}", "verdict"]
    rows = []
    for metric in (m for m in shown if m in result.metrics):
        row = [
            metric.replace("path_length_m", "path (m)"),
            _cell(metric, result.means[0][metric], result.bounds[0][metric]),
        ]
        for i in range(1, len(runs)):
            d, bounds = result.differences[i - 1][metric], result.difference_bounds[i - 1][metric]
            row += [
                _cell(metric, result.means[i][metric], result.bounds[i][metric]),
                _cell(metric, d, bounds, signed=True),
                verdict(metric, bounds),
            ]
        rows.append(row)
    unit = "episodes" if first.protocol == "objnav" else "objects"
    habits = ", ".join(map(str, first.habits))
    title = (
        f"{PROTOCOLS[first.protocol]}, habit {habits} ({', '.join(first.splits)}): {len(first.units)} {unit} of "
        f"{result.homes} homes, paired; [{result.method['interval']}, {result.method['resamples']} resamples, "
        f"seed {result.method['seed']}]"
    )
    note = "SR and SPL in %, their differences in points." if first.protocol == "objnav" else "minFDE in metres."
    return f"{title}\n\n{markdown_table(header, rows)}\n\n{note}"


def plot(result: Comparison, path: Path) -> None:
    """The runs' curves (SR@K or minFDE@K) with their bands, beside each difference to the first run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = result.runs[0]
    curve = {k: c for k, c in CURVES[first.protocol].items() if c in result.metrics}
    ks = np.array(list(curve))
    scale = 100 if first.protocol == "objnav" else 1
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, run in enumerate(result.runs):
        mean = scale * np.array([result.means[i][c] for c in curve.values()])
        low, high = (scale * np.array([result.bounds[i][c][j] for c in curve.values()]) for j in (0, 1))
        left.plot(ks, mean, "o-", color=colours[i % len(colours)], label=run.label, ms=4)
        left.fill_between(ks, low, high, color=colours[i % len(colours)], alpha=0.2, lw=0)
        if i:
            d = scale * np.array([result.differences[i - 1][c] for c in curve.values()])
            dl, dh = (scale * np.array([result.difference_bounds[i - 1][c][j] for c in curve.values()]) for j in (0, 1))
            right.plot(ks, d, "o-", color=colours[i % len(colours)], label=f"{run.label} - {first.label}", ms=4)
            right.fill_between(ks, dl, dh, color=colours[i % len(colours)], alpha=0.2, lw=0)
    right.axhline(0, color="0.3", lw=0.8)
    name = "SR@K (%)" if first.protocol == "objnav" else "minFDE@K (m)"
    for ax, ylabel in (
        (left, name),
        (right, f"difference to {first.label}" + (" (points)" if scale == 100 else " (m)")),
    ):
        ax.set_xlabel("K (goals)" if first.protocol == "objnav" else "K (samples)")
        ax.set_ylabel(ylabel)
        ax.set_xticks(ks)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    if first.protocol == "distributional":
        for ax in (left, right):
            ax.set_xscale("log")
            ax.set_xticks(ks, [str(k) for k in ks])
    fig.suptitle(
        f"{PROTOCOLS[first.protocol]}, habit {', '.join(map(str, first.habits))} ({', '.join(first.splits)}): "
        f"bands are {result.method['interval']} ({result.homes} homes, {result.method['resamples']} resamples)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def default_plot(runs: list[Run]) -> Path:
    names = "_vs_".join(run.label.replace(" ", "_").replace("/", "_") for run in runs[:2])
    return Path("outputs") / "compare" / f"{names}_{time.strftime('%Y%m%d-%H%M%S')}.png"


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run output folders (or a file in one); A first")
    parser.add_argument(
        "--plot", type=Path, metavar="PATH", help="the figure (default outputs/compare/<A>_vs_<B>_<date-time>.png)"
    )
    parser.add_argument(
        "--resamples",
        type=bounded_int("--resamples", 100),
        default=bootstrap.RESAMPLES,
        help=f"bootstrap resamples of the homes (default {bootstrap.RESAMPLES})",
    )
    parser.add_argument(
        "--seed",
        type=bounded_int("--seed", 0),
        default=bootstrap.SEED,
        help=f"seed of the bootstrap's generator (default {bootstrap.SEED}): the same runs give the same intervals",
    )
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    try:
        runs = [read_run(spec) for spec in args.runs]
        labels = [run.label for run in runs]
        for run in runs:  # the same method twice: told apart by its folder
            if labels.count(run.label) > 1:
                run.label = f"{run.label} ({run.path.name})"
        result = compare(runs, args.resamples, args.seed)
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table(result))
    if result.fewest_homes < FEW_HOMES:
        print(
            f"warning: {result.fewest_homes} homes a habit; a percentile bootstrap over so few homes gives intervals "
            f"too narrow to cite (the protocols run {MINIVAL_HOMES} minival homes)",
            file=sys.stderr,
        )
    path = args.plot or default_plot(runs)
    try:
        plot(result, path)
    except OSError as exc:
        print(output_error(path, exc), file=sys.stderr)
        return 2
    curve = "SR@K" if runs[0].protocol == "objnav" else "minFDE@K"
    print(f"{curve} curves with their bands in {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
