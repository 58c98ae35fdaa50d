"""Whether two runs' episode rows are the same, row by row: a layout change must leave every row as it was,
and a library change says how many it moves and by how much.

    python benchmarks/rows_identical.py BEFORE/episodes.jsonl AFTER/episodes.jsonl --label main_job

Rows are paired by episode index and compared without what a run does not decide by itself: wall time,
the log's path and the checkpoint hashes a row carries (`checkpoints`, which rows written before it
existed lack). The result goes under --label into benchmarks/results/rows_identical.json, beside the
other labels there: rows, identical, the first differing index, how many rows differ in each field, and
the paired differences (after - before) of SR@1, mSR and mSPL with their per-episode standard errors
(`eval.core.metrics.paired_episodes`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from harness import RESULTS, parser, write_result

from eval.core.metrics import paired_episodes, per_episode_record

IGNORED = ("wall_time_s", "mcap", "checkpoints")


def rows(path: Path) -> dict[int, dict]:
    out = {}
    for line in path.read_text().splitlines():
        row = {k: v for k, v in json.loads(line).items() if k not in IGNORED}
        out[row["index"]] = row
    return out


def differing_fields(before: dict[int, dict], after: dict[int, dict]) -> dict[str, int]:
    """How many of the rows both runs have differ in each field (the fields that differ somewhere)."""
    common = sorted(before.keys() & after.keys())
    fields = sorted({f for k in common for f in before[k].keys() | after[k].keys()})
    counts = {f: sum(before[k].get(f) != after[k].get(f) for k in common) for f in fields}
    return {f: n for f, n in counts.items() if n}


def paired_scores(before: dict[int, dict], after: dict[int, dict]) -> dict:
    """SR@1, mSR and mSPL of the rows both runs have: each run's rate and the paired difference (after -
    before) with its standard error over episodes, in percentage points."""
    common = sorted(before.keys() & after.keys())
    a, b = (per_episode_record([rows[k] for k in common]) for rows in (after, before))
    out = {}
    for column in ("SR@1", "mSR", "mSPL"):
        _, mean, se = paired_episodes(a, b, column)
        out[column] = {"difference": round(100 * mean, 3), "se": round(100 * se, 3)}
    return out


def main() -> int:
    cli = parser(__doc__, out="rows_identical.json")
    cli.add_argument("before", type=Path, help="the earlier run's episodes.jsonl")
    cli.add_argument("after", type=Path, help="the later run's episodes.jsonl")
    cli.add_argument("--label", required=True, help="the comparison's name in the result file")
    args = cli.parse_args()
    try:
        before, after = rows(args.before), rows(args.after)
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: cannot read the rows: {exc}", file=sys.stderr)
        return 2
    differing = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    entry = {
        "before": str(args.before),
        "after": str(args.after),
        "rows": [len(before), len(after)],
        "identical": len(before.keys() & after.keys()) - len([k for k in differing if k in before and k in after]),
        "first_difference": differing[0] if differing else None,
        "differing_fields": differing_fields(before, after),
        "paired_after_minus_before": paired_scores(before, after),
        "ignored": list(IGNORED),
    }
    path = args.out if Path(args.out).is_absolute() else RESULTS / args.out
    previous = json.loads(path.read_text()) if path.is_file() else {}
    comparisons = {**previous.get("comparisons", {}), args.label: entry}
    write_result(path, {"comparisons": comparisons})
    print(f"{args.label}: {entry['identical']} of {len(before)} / {len(after)} rows identical")
    if differing:
        print("  rows differing per field: " + ", ".join(f"{f} {n}" for f, n in entry["differing_fields"].items()))
        print(
            "  after - before (points, SE): "
            + ", ".join(
                f"{c} {v['difference']:+.2f} ({v['se']:.2f})" for c, v in entry["paired_after_minus_before"].items()
            )
        )
    return 0 if not differing else 1


if __name__ == "__main__":
    sys.exit(main())
