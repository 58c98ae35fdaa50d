"""What every benchmark shares: its command line's common options and its result file.

    from harness import add_habit_option, parser, write_result   # benchmarks/ is on sys.path when a script runs

    args = parser(__doc__, out="speed.json", data=True).parse_args()
    write_result(args.out, result)

`parser` gives `--data` (the data set root, `eval.cli.add_data_option`, as the evaluation commands have
it) and `--out` (where the result file goes, by default benchmarks/results/<the script's file>);
`add_habit_option` / `add_habits_option` give `--habit H` / `--habits H [H ...]` of `sim.dataset.HABIT_IDS`.
`write_result` writes the JSON with a "stamp": the git commit (`eval.core.provenance.code_version`)
and the machine (`eval.core.provenance.machine`: CPU model, cores, Python, library versions), the same
record the evaluation commands keep in their provenance.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from sim.dataset import HABIT_IDS

from eval.cli import add_data_option
from eval.core.provenance import cpu_model, machine, write_result

__all__ = [
    "RESULTS",
    "HABIT_IDS",
    "add_data_option",
    "add_habit_option",
    "add_habits_option",
    "add_out_option",
    "cpu_model",
    "machine",
    "parser",
    "write_result",
]

RESULTS = Path(__file__).resolve().parent / "results"


def parser(
    doc: str | None = None, *, out: str | Path | None = None, out_help: str | None = None, data: bool = False
) -> argparse.ArgumentParser:
    """A benchmark's parser, described by its docstring's first paragraph; with `out`, --out (a name
    is under benchmarks/results/); with `data`, --data."""
    script = Path(sys.argv[0])
    prog = f"python benchmarks/{script.name}" if script.resolve().parent == RESULTS.parent else None
    made = argparse.ArgumentParser(prog=prog, description=doc.split("\n\n")[0] if doc else None)
    if data:
        add_data_option(made)
    if out is not None:
        add_out_option(made, out, out_help)
    return made


def add_out_option(parser: argparse.ArgumentParser, default: str | Path | None, help: str | None = None) -> None:
    """--out: a bare file name is under benchmarks/results/; None leaves the default to the script (`help` says it)."""
    if default is not None:
        default = Path(default)
        default = default if default.is_absolute() or len(default.parts) > 1 else RESULTS / default
        shown = default.relative_to(RESULTS.parent.parent) if default.is_relative_to(RESULTS.parent.parent) else default
        help = help or f"the result file (default {shown})"
    parser.add_argument("--out", type=Path, default=default, help=help)


def add_habit_option(parser: argparse.ArgumentParser, default: int | None = None) -> None:
    """--habit H, one of HABIT_IDS; required without a default."""
    parser.add_argument(
        "--habit",
        type=int,
        choices=HABIT_IDS,
        default=default,
        required=default is None,
        help="the habit" + ("" if default is None else f" (default {default})"),
    )


def add_habits_option(parser: argparse.ArgumentParser, default: Sequence[int] = HABIT_IDS) -> None:
    """--habits H [H ...], of HABIT_IDS (default all)."""
    parser.add_argument(
        "--habits",
        type=int,
        nargs="+",
        choices=HABIT_IDS,
        default=list(default),
        help=f"the habits (default {' '.join(map(str, default))})",
    )
