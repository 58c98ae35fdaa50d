"""The ablation tables: the study's base (`ablation` recipe) and its five ablations, each under the
distributional protocol and ObjNav, per habit and averaged over the habits, with paired standard
errors against the base (per object for minFDE, per episode for SR).

    python -m eval.ablations --habits 1 2 3        # after python -m flowmaps.ablations --habits 1 2 3

Each run writes into <out>/<row>/habit<h>/{distributional,objnav}/ and resumes (ObjNav rows already
there are kept; a finished distributional run is read back), then <out>/ablations.json and
<out>/tables.md; `--results` also copies the JSON to benchmarks/results/ablations.json, which
`python benchmarks/tables.py` renders into the README.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

if __package__ in (None, ""):  # python eval/ablations.py: import from the repository root, not from eval/
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from eval import distributional, metrics, objnav  # noqa: E402
from eval.cli import add_data_option, add_workers_option, output_error  # noqa: E402
from eval.metrics import paired_difference  # noqa: E402
from eval.tables import DISTRIBUTIONAL_COLUMNS, OBJNAV_COLUMNS, distributional_cells, markdown_table, objnav_cells  # noqa: E402
from flowmaps.ablations import RECIPE  # noqa: E402
from flowmaps.configs import ABLATIONS  # noqa: E402

ROWS = {RECIPE: "full model", **{f"{RECIPE}+{a}": a.replace("_", " ") for a in ABLATIONS}}
RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "ablations.json"


def run_row(row: str, habit: int, args, out: Path) -> tuple[list[dict], list[dict]]:
    """(distributional rows, ObjNav rows) of one configuration on one habit; runs what is missing."""
    dist_dir, nav_dir = out / row / f"habit{habit}" / "distributional", out / row / f"habit{habit}" / "objnav"
    common = ["--data", str(args.data), "--workers", str(args.workers), "--flowmaps-config", row]
    roots = [arg for root in args.checkpoints or [] for arg in ("--checkpoints", str(root))]
    if not (dist_dir / "summary.json").is_file():
        extra = ["--homes", str(args.homes)] if args.homes else []
        if distributional.main(["--habit", str(habit), "--methods", "flowmaps", "--out", str(dist_dir)]
                               + common + roots + extra) != 0:
            raise RuntimeError(f"the distributional run of {row} on habit {habit} failed (see above)")
    extra = ["--episodes", str(args.episodes)] if args.episodes else []
    if objnav.main(["--habit", str(habit), "--method", "flowmaps", "--no-mcap", "--out", str(nav_dir), "--resume"]
                   + common + roots + extra) != 0:
        raise RuntimeError(f"the ObjNav run of {row} on habit {habit} failed (see above)")
    read = lambda path: [json.loads(line) for line in path.read_text().splitlines() if line.strip()]  # noqa: E731
    return read(dist_dir / "rows.jsonl"), read(nav_dir / "episodes.jsonl")


def min_fde_by_object(habits: dict) -> dict:
    """(habit, home, object) -> minFDE@50 of a row's distributional runs."""
    return {(h, r["home"], r["object"]): r["minFDE"] for h, (dist, _) in habits.items() for r in dist}


def found_by_episode(habits: dict, k: int) -> dict:
    """(habit, episode) -> 1.0 when the target was found within the first k goals."""
    return {(h, r["index"]): float(r["found_depth"] is not None and r["found_depth"] <= k)
            for h, (_, nav) in habits.items() for r in nav}


def compare(results: dict[str, dict[int, tuple[list[dict], list[dict]]]]) -> dict:
    """Per row: the two protocols' summaries per habit and averaged, and the paired differences to the
    base (minFDE per (habit, home, object); SR@1 and SR@10 per (habit, episode))."""
    table = {}
    for row, habits in results.items():
        entry = {"label": ROWS[row], "per_habit": {
            str(h): {"distributional": distributional.summarise(dist),
                     "objnav": metrics.objnav_summary(objnav.outcomes_of(nav))} for h, (dist, nav) in habits.items()}}
        for protocol in ("distributional", "objnav"):
            values = [h[protocol] for h in entry["per_habit"].values()]
            entry[protocol] = {c: float(np.mean([v[c] for v in values])) for c in values[0]}
        if row != RECIPE:
            base = results[RECIPE]
            entry["minus_base"] = {}
            for name, keyed in (("minFDE", min_fde_by_object), ("SR@1", lambda r: found_by_episode(r, 1)),
                                ("SR@10", lambda r: found_by_episode(r, 10))):
                differences, mean, error = paired_difference(keyed(habits), keyed(base))
                entry["minus_base"][name] = {"mean": mean, "standard_error": error, "n": len(differences)}
        table[row] = entry
    return table


def tables(result: dict) -> str:
    """The two tables in the paper's layout (averaged over the habits), with the paired differences."""
    def delta(entry, name, scale=1.0, digits=3):
        d = entry.get("minus_base", {}).get(name)
        return "" if d is None else f"{scale * d['mean']:+.{digits}f} ± {scale * d['standard_error']:.{digits}f}"

    habits = sorted({h for entry in result.values() for h in entry["per_habit"]})
    dist = markdown_table(["ablation", *DISTRIBUTIONAL_COLUMNS, "minFDE - base (SE)"],
                          ([e["label"], *distributional_cells(e["distributional"]), delta(e, "minFDE")]
                           for e in result.values()))
    nav = markdown_table(["ablation", *OBJNAV_COLUMNS, "SR@1 - base (SE, pts)", "SR@10 - base (SE, pts)"],
                         ([e["label"], *objnav_cells(e["objnav"]), delta(e, "SR@1", 100, 1), delta(e, "SR@10", 100, 1)]
                          for e in result.values()))
    return (f"### Ablations, distributional (mean over habits {', '.join(habits)})\n\n{dist}\n\n"
            f"### Ablations, ObjNav (mean over habits {', '.join(habits)})\n\n{nav}\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.ablations", description=__doc__.split("\n\n")[0])
    parser.add_argument("--habits", type=int, nargs="+", default=[1, 2, 3], choices=(1, 2, 3))
    add_data_option(parser)
    parser.add_argument("--checkpoints", type=Path, action="append",
                        help="where the study's runs are read (repeatable; default: runs/, then checkpoints/)")
    add_workers_option(parser)
    parser.add_argument("--homes", type=int, help="distributional: only the first N minival homes (a quick look)")
    parser.add_argument("--episodes", type=int, help="ObjNav: only the first N episodes (a quick look)")
    parser.add_argument("--out", type=Path, default=Path("outputs") / "ablations",
                        help="where the runs and the tables go (default outputs/ablations/)")
    parser.add_argument("--results", action="store_true",
                        help=f"also write the JSON to {RESULTS.relative_to(RESULTS.parents[2])} for the README")
    args = parser.parse_args(argv)
    try:
        results = {row: {habit: run_row(row, habit, args, args.out) for habit in args.habits} for row in ROWS}
        result = compare(results)
        args.out.mkdir(parents=True, exist_ok=True)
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
