"""The ablation tables: the study's base (`ablation` recipe) and its five ablations, each under the
distributional protocol and ObjNav, per habit and averaged over the habits, with paired standard
errors against the base (per object for minFDE, per episode for SR).

    python -m eval.ablations --habits 1 --results   # after python -m flowmaps.ablations --habits 1
    python -m eval.ablations --habits 2 --rows no_type_emb no_scene_encoder --results   # some rows only

Each run writes into <out>/<row>/habit<h>/{distributional,objnav}/ and resumes (ObjNav rows already
there are kept; a finished distributional run is read back), then one compact record file per habit
(<out>/habit<h>.json: summaries, per-object minFDE, per-episode found depth), and the tables over
every habit file in <out> (<out>/ablations.json, <out>/tables.md). `--rows` evaluates some rows only;
they join the rows already in the habit's file, so a habit's rows may be evaluated in separate
runs, and a habit joins the tables once all six rows are recorded. With `--results` the habit files
go to benchmarks/results/ablations/ and the tables cover every habit there, so habits evaluated in
separate runs combine; `python benchmarks/tables.py` renders benchmarks/results/ablations.json
into docs/results.md.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from sim.dataset import HABIT_IDS

import numpy as np

from eval import distributional, objnav
from eval.cli import CommandParser, add_data_option, add_workers_option, output_error, positive_int
from eval.core import metrics
from eval.core.metrics import paired_difference
from eval.core.tables import habit_tables, summary_tables
from flowmaps.ablations import RECIPE, ROW_NAMES, ablation_of, run_name
from flowmaps.configs import ABLATIONS

ROWS = {RECIPE: "full model", **{f"{RECIPE}+{a}": a.replace("_", " ") for a in ABLATIONS}}
RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "ablations.json"
PER_HABIT = RESULTS.with_suffix("")  # benchmarks/results/ablations/habit<h>.json, one file a habit


def run_row(row: str, habit: int, args, out: Path) -> tuple[list[dict], list[dict]]:
    """(distributional rows, ObjNav rows) of one configuration on one habit; runs what is missing."""
    dist_dir, nav_dir = out / row / f"habit{habit}" / "distributional", out / row / f"habit{habit}" / "objnav"
    common = ["--data", str(args.data), "--workers", str(args.workers), "--flowmaps-config", row]
    roots = [arg for root in args.checkpoints or [] for arg in ("--checkpoints", str(root))]
    if not (dist_dir / "summary.json").is_file():
        extra = ["--homes", str(args.homes)] if args.homes else []
        if (
            distributional.main(
                ["--habit", str(habit), "--methods", "flowmaps", "--out", str(dist_dir), "--overwrite"]
                + common
                + roots
                + extra
            )
            != 0
        ):
            raise RuntimeError(f"the distributional run of {row} on habit {habit} failed (see above)")
    extra = ["--episodes", str(args.episodes)] if args.episodes else []
    if (
        objnav.main(
            ["--habit", str(habit), "--method", "flowmaps", "--no-mcap", "--out", str(nav_dir), "--resume"]
            + common
            + roots
            + extra
        )
        != 0
    ):
        raise RuntimeError(f"the ObjNav run of {row} on habit {habit} failed (see above)")
    read = lambda path: [json.loads(line) for line in path.read_text().splitlines() if line.strip()]  # noqa: E731
    return read(dist_dir / "rows.jsonl"), read(nav_dir / "episodes.jsonl")


def record(dist: list[dict], nav: list[dict], checkpoints: list[dict] | None = None) -> dict:
    """What the tables need of one row on one habit: both protocols' summaries, and the per-object
    minFDE@50 ("<home>/<object>") and per-episode found depth (None: not found) for the paired errors;
    with the checkpoints evaluated (path, sha256, step), so a row retrained in another run can be
    checked against them."""
    return {
        **({"checkpoints": checkpoints} if checkpoints else {}),
        "distributional": distributional.summarise(dist),
        "objnav": metrics.objnav_summary(metrics.outcomes_of(nav)),
        "minFDE": {f"{r['home']}/{r['object']}": round(float(r["minFDE"]), 6) for r in dist},
        "found_depth": {str(r["index"]): r["found_depth"] for r in nav},
    }


def checkpoints_of(row: str, habit: int, out: Path) -> list[dict]:
    """The checkpoints a row's ObjNav run loaded (path, sha256, step), from its summary."""
    summary = out / row / f"habit{habit}" / "objnav" / "summary.json"
    loaded = json.loads(summary.read_text())["provenance"]["checkpoints"] if summary.is_file() else []
    return [{k: c.get(k) for k in ("path", "sha256", "step")} for c in loaded]


def min_fde_by_object(habits: dict[str, dict]) -> dict:
    """(habit, "<home>/<object>") -> minFDE@50 of a row's records."""
    return {(h, key): value for h, rec in habits.items() for key, value in rec["minFDE"].items()}


def found_by_episode(habits: dict[str, dict], k: int) -> dict:
    """(habit, episode) -> 1.0 when the target was found within the first k goals."""
    return {
        (h, key): float(depth is not None and depth <= k)
        for h, rec in habits.items()
        for key, depth in rec["found_depth"].items()
    }


def compare(records: dict[str, dict[str, dict]]) -> dict:
    """Per row: the two protocols' summaries per habit and averaged over the habits, and the paired
    differences to the base (minFDE per (habit, home, object); SR@1 and SR@10 per (habit, episode)).
    records: row -> habit ("1") -> `record`. Only the habits with all six rows recorded are compared."""
    complete = complete_habits(records)
    records = {row: {h: rec for h, rec in habits.items() if h in complete} for row, habits in records.items()}
    table = {}
    for row, habits in records.items():
        entry = {
            "label": ROWS[row],
            "per_habit": {
                h: {"distributional": rec["distributional"], "objnav": rec["objnav"]}
                for h, rec in sorted(habits.items())
            },
        }
        for protocol in ("distributional", "objnav"):
            values = [h[protocol] for h in entry["per_habit"].values()]
            entry[protocol] = {c: float(np.mean([v[c] for v in values])) for c in values[0]}
        if row != RECIPE:
            base = records[RECIPE]
            entry["minus_base"] = paired(habits, base)
            for h in entry["per_habit"]:
                entry["per_habit"][h]["minus_base"] = paired({h: habits[h]}, {h: base[h]})
        table[row] = entry
    return table


def paired(habits: dict[str, dict], base: dict[str, dict]) -> dict:
    """A row's paired differences to the base: minFDE per object, SR@1 and SR@10 per episode."""
    out = {}
    for name, keyed in (
        ("minFDE", min_fde_by_object),
        ("SR@1", lambda r: found_by_episode(r, 1)),
        ("SR@10", lambda r: found_by_episode(r, 10)),
    ):
        differences, mean, error = paired_difference(keyed(habits), keyed(base))
        out[name] = {"mean": mean, "standard_error": error, "n": len(differences)}
    return out


def tables(result: dict) -> str:
    """The summary tables with the claims, then one table per habit."""
    return summary_tables(result) + "\n" + habit_tables(result)


def complete_habits(records: dict[str, dict[str, dict]]) -> list[str]:
    """The habits every row of the study has a record of."""
    habits = {h for rows in records.values() for h in rows}
    return sorted(h for h in habits if all(h in records.get(row, {}) for row in ROWS))


def load_records(directory: Path) -> dict[str, dict[str, dict]]:
    """row -> habit -> record, from the per-habit files `--results` writes (habit<h>.json)."""
    records: dict[str, dict[str, dict]] = {}
    for path in sorted(directory.glob("habit*.json")):
        habit = path.stem.removeprefix("habit")
        for row, rec in json.loads(path.read_text()).items():
            records.setdefault(row, {})[habit] = rec
    return records


def main(argv=None) -> int:
    parser = CommandParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--habits", type=int, nargs="+", default=list(HABIT_IDS), choices=HABIT_IDS)
    add_data_option(parser)
    parser.add_argument(
        "--checkpoints",
        type=Path,
        action="append",
        help="where the study's runs are read (repeatable; default: runs/, then checkpoints/)",
    )
    add_workers_option(parser)
    parser.add_argument(
        "--rows",
        nargs="+",
        choices=ROW_NAMES,
        metavar="ROW",
        help=f"evaluate only these rows ({', '.join(ROW_NAMES)}; default all); they join the rows "
        "already recorded for the habit",
    )
    parser.add_argument(
        "--homes", type=positive_int("--homes"), help="distributional: only the first N minival homes (a quick look)"
    )
    parser.add_argument(
        "--episodes", type=positive_int("--episodes"), help="ObjNav: only the first N episodes (a quick look)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("outputs") / "ablations",
        help="where the runs and the tables go (default outputs/ablations/)",
    )
    parser.add_argument(
        "--results",
        action="store_true",
        help=f"also write each habit's records to {PER_HABIT.relative_to(RESULTS.parents[2])}/ and the tables "
        f"over every habit there to {RESULTS.relative_to(RESULTS.parents[2])} for docs/results.md",
    )
    args = parser.parse_or_exit_code(argv)
    if isinstance(args, int):
        return args
    try:
        rows = [run_name(ablation_of(name)) for name in args.rows] if args.rows else list(ROWS)
        evaluated = {
            str(habit): {
                row: record(*run_row(row, habit, args, args.out), checkpoints_of(row, habit, args.out)) for row in rows
            }
            for habit in args.habits
        }
        args.out.mkdir(parents=True, exist_ok=True)
        folders = [args.out] + ([PER_HABIT] if args.results else [])  # with --results, the habits evaluated now
        for folder in folders:  # join those in benchmarks/results/ablations/
            folder.mkdir(parents=True, exist_ok=True)
            for habit, recorded in evaluated.items():
                path = folder / f"habit{habit}.json"
                earlier = json.loads(path.read_text()) if path.is_file() else {}
                merged = {row: recorded.get(row, earlier.get(row)) for row in ROWS if row in recorded or row in earlier}
                path.write_text(json.dumps(merged) + "\n")
        records = load_records(PER_HABIT if args.results else args.out)
        for habit in sorted({h for habits in records.values() for h in habits} - set(complete_habits(records))):
            have = [ROWS[row] for row in ROWS if habit in records.get(row, {})]
            print(
                f"habit {habit}: {len(have)} of {len(ROWS)} rows recorded ({', '.join(have)}); it joins the tables "
                f"when all are"
            )
        if not complete_habits(records):
            print("no habit has all its rows recorded yet: no tables")
            return 0
        result = compare(records)
        (args.out / "ablations.json").write_text(json.dumps(result, indent=1) + "\n")
        text = tables(result)
        (args.out / "tables.md").write_text(text)
        if args.results:
            shutil.copyfile(args.out / "ablations.json", RESULTS)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(output_error(args.out, exc), file=sys.stderr)
        return 2
    print(text)
    print(f"tables and ablations.json in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
