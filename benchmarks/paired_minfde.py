"""Paired per-object minFDE@50 of two methods of one distributional run (or of two runs).

    python benchmarks/paired_minfde.py ROWS [ROWS2] [--a flowmaps] [--b freqprior]

ROWS: the rows.jsonl that `eval/distributional.py` writes (one row per method, home and object). Prints
the objects both methods have, the mean of a - b with its standard error, and the share of objects on
which a is lower.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from harness import parser as benchmark_parser

from eval.core.metrics import paired_min_fde


def per_object(paths: list[Path], method: str) -> dict[tuple, float]:
    rows = (json.loads(line) for path in paths for line in path.read_text().splitlines() if line.strip())
    return {(r["habit"], r["home"], r["object"]): r["minFDE"] for r in rows if r["method"] == method}


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__.split("\n")[0])
    parser.add_argument("rows", type=Path, nargs="+", help="rows.jsonl of eval/distributional.py runs")
    parser.add_argument("--a", default="flowmaps")
    parser.add_argument("--b", default="freqprior")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.rows if not p.is_file()]
    if missing:
        print(f"error: no such file: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        result = paired_min_fde(per_object(args.rows, args.a), per_object(args.rows, args.b))
    except ValueError as exc:
        print(f"error: {exc} (methods {args.a!r} and {args.b!r} in {[str(p) for p in args.rows]})", file=sys.stderr)
        return 2
    print(json.dumps({"a": args.a, "b": args.b, **result}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
