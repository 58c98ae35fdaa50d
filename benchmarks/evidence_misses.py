"""How often the belief search's evidence is wrong about the receptacle the target is on, from the
episode rows of `eval/objnav.py --search belief` runs: the measured basis for the evidence rule.

    python benchmarks/evidence_misses.py outputs/objnav/<belief run> [<more runs>] [--data data]

For every episode, the true receptacle at tau_f (the data set's assignment) against the search's
record (`notes.belief_search`): its plans (the receptacle chosen at each re-plan, the belief then)
and its evidence events (points seen empty, mass removed). Counted per run:
- visits to the true receptacle that ended without the target seen (a re-plan followed), against
  those that found it: the visit miss rate, which `VISIT_MISS` (the share of mass a completed visit
  leaves) stands for;
- episodes where points of the true receptacle were seen empty before the target was found, the
  share of its mass so removed, and episodes that failed after its mass fell below 1 % of the belief:
  what a per-point miss probability instead of a hard zero could rescue.
Writes benchmarks/results/evidence_misses.json: one entry a run, keyed habit<h>_<method>, with the trial
rule's label after it for a run under another rule than the one in use (habit2_flowmaps_spread0).
"""

from __future__ import annotations

import json
import sys
from dataclasses import fields
from pathlib import Path

from sim.dataset import home_path, load_home

from harness import parser as benchmark_parser
from harness import write_result

from eval.env.belief_search import VISIT_MISS, EvidenceRule

LOST = 0.01  # the true receptacle's share of the belief below which it counts as given up


def episode_record(row: dict, true_receptacle: int) -> dict:
    search = row["notes"]["belief_search"]
    plans, found = search["plans"], row["found_depth"] is not None
    key = str(true_receptacle)
    goals = [p["goal"] for p in plans]
    # A plan's goal is driven to until the next re-plan or the episode's end; the last plan of a found
    # episode is where the target was seen.
    misses = sum(1 for k, g in enumerate(goals) if g == true_receptacle and k < len(goals) - 1)
    hits = int(found and bool(goals) and goals[-1] == true_receptacle)
    removed = sum(e["mass"] for e in search["evidence"] if key in e["points"])
    initial = plans[0]["belief"].get(key, 0.0) if plans else 0.0
    least = min((p["belief"].get(key, 0.0) for p in plans), default=0.0)
    return {
        "found": found,
        "visit_misses": misses,
        "visit_hits": hits,
        "true_initial": initial,
        "true_removed_by_points": removed,
        "true_least": least,
        "lost_then_failed": (not found) and least < LOST,
    }


def summarise(records: list[dict]) -> dict:
    misses = sum(r["visit_misses"] for r in records)
    hits = sum(r["visit_hits"] for r in records)
    touched = [r for r in records if r["true_removed_by_points"] > 0]
    return {
        "episodes": len(records),
        "found": sum(r["found"] for r in records),
        "visits_to_true_receptacle": misses + hits,
        "visit_misses": misses,
        "visit_miss_rate": misses / (misses + hits) if misses + hits else None,
        "episodes_true_points_seen_empty": len(touched),
        "mean_share_of_true_mass_removed_by_points": (
            sum(r["true_removed_by_points"] / r["true_initial"] for r in touched if r["true_initial"] > 0)
            / max(1, sum(r["true_initial"] > 0 for r in touched))
        ),
        "failed_after_true_receptacle_lost": sum(r["lost_then_failed"] for r in records),
        "failed": sum(not r["found"] for r in records),
    }


def run_info(run: Path) -> dict:
    return json.loads((run / "run.json").read_text()) if (run / "run.json").is_file() else {}


def run_rule(run: Path) -> EvidenceRule:
    """The evidence rule a run was made under (from its run.json; the rule in use where it has none)."""
    info = run_info(run)
    return EvidenceRule(**{f.name: info[f.name] for f in fields(EvidenceRule) if f.name in info})


def run_command(run: Path, rows: list[dict]) -> str:
    """The eval/objnav.py command that made a run's rows (from its run.json where it has one)."""
    info = run_info(run)
    options = info.get("provenance", {}).get("options", {})
    parts = ["python eval/objnav.py", f"--habit {rows[0]['habit']}", f"--method {rows[0]['method']}", "--search belief"]
    if info.get("planner", "lookahead") != "lookahead":
        parts.append(f"--planner {info['planner']}")
    parts += run_rule(run).options()
    if options.get("episodes"):
        parts.append(f"--episodes {options['episodes']}")
    return " ".join(parts + ["--no-mcap"])


def main() -> int:
    parser = benchmark_parser(__doc__, out="evidence_misses.json", data=True)
    parser.add_argument("runs", type=Path, nargs="+", help="eval/objnav.py --search belief output folders")
    args = parser.parse_args()
    # runs measured earlier stay, under their habit, method and rule, unless measured again now
    earlier = json.loads(args.out.read_text()).get("runs", {}) if args.out.is_file() else {}
    result = {"visit_miss_constant": VISIT_MISS, "lost_below": LOST, "runs": earlier}
    for run in args.runs:
        path = run / "episodes.jsonl"
        if not path.is_file():
            parser.error(f"{run} holds no episodes.jsonl; give a finished eval/objnav.py --search belief folder")
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if any("belief_search" not in r.get("notes", {}) for r in rows):
            parser.error(f"{run} is not a belief-search run (its rows have no notes.belief_search)")
        homes: dict[int, object] = {}
        records = []
        for row in rows:
            record = homes.get(row["home_seed"])
            if record is None:
                record = homes[row["home_seed"]] = load_home(
                    home_path(args.data, row["habit"], "val", row["home_seed"])
                )
            records.append(episode_record(row, int(record.assignment[row["tau_f"], row["target"]])))
        summary = summarise(records)
        key = f"habit{rows[0]['habit']}_{rows[0]['method']}{run_rule(run).label()}"  # a trial rule's runs apart
        result["runs"][key] = {"command": run_command(run, rows), **summary}
        print(f"{run}: {json.dumps(summary)}")
    write_result(args.out, result)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
