"""Whether two runs' episode rows are the same, row by row: a layout change must leave every row as it was.

    python benchmarks/rows_identical.py BEFORE/episodes.jsonl AFTER/episodes.jsonl --label main_job

Rows are paired by episode index and compared without what a run does not decide by itself: wall time,
the log's path and the checkpoint hashes a row carries (`checkpoints`, which rows written before it
existed lack). The result (rows, identical, the first differing index) goes under --label into
benchmarks/results/rows_identical.json, beside the other labels there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from harness import RESULTS, parser, write_result

IGNORED = ("wall_time_s", "mcap", "checkpoints")


def rows(path: Path) -> dict[int, dict]:
    out = {}
    for line in path.read_text().splitlines():
        row = {k: v for k, v in json.loads(line).items() if k not in IGNORED}
        out[row["index"]] = row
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
        "ignored": list(IGNORED),
    }
    path = args.out if Path(args.out).is_absolute() else RESULTS / args.out
    previous = json.loads(path.read_text()) if path.is_file() else {}
    comparisons = {**previous.get("comparisons", {}), args.label: entry}
    write_result(path, {"comparisons": comparisons})
    print(f"{args.label}: {entry['identical']} of {len(before)} / {len(after)} rows identical")
    return 0 if not differing else 1


if __name__ == "__main__":
    sys.exit(main())
