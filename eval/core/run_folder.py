"""A run's output folder, one rule for every command that writes one: a folder that holds another run's
rows is refused unless the run continues it (`--resume`, which refuses when anything that changes rows
differs, naming the first difference) or replaces it (`--overwrite`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path


class RunError(ValueError):
    """A run that cannot start or go on; the message is one line (the rows written so far stay)."""


def _episode_row(line: bytes) -> dict:
    row = json.loads(line)
    if not isinstance(row, dict) or "index" not in row:
        raise ValueError("not an episode row")
    return row


def rows_to_resume(out: Path, run_key: dict) -> dict[int, dict]:
    """The finished rows of an earlier run in `out`, by episode index; a ValueError when `out` holds
    another run (another method, habit, seed or FlowMaps configuration). A torn last line (what a
    kill or a full disk leaves) is cut off with a warning: its episode runs again."""
    episodes_file, run_file = out / "episodes.jsonl", out / "run.json"
    if not episodes_file.is_file():
        return {}
    lines = episodes_file.read_bytes().splitlines(keepends=True)
    rows, intact = [], 0  # intact: bytes of the file up to the last complete row
    for number, line in enumerate(lines, 1):
        try:
            rows += [_episode_row(line)] if line.strip() else []
        except ValueError:
            if number < len(lines):
                raise ValueError(
                    f"{episodes_file}: line {number} is not a JSON row; the file is damaged "
                    f"(move it away to start over)"
                ) from None
            break
        intact += len(line)
    before = (
        json.loads(run_file.read_text())
        if run_file.is_file()
        else {k: rows[0][k] for k in ("method", "habit")}
        if rows
        else {}
    )
    differs = [f"{k} {before[k]!r} (asked {run_key[k]!r})" for k in run_key if k in before and before[k] != run_key[k]]
    if differs:
        raise ValueError(
            f"{out} holds another run ({differs[0]}); --resume continues only the same run (method, "
            f"habit, seed, checkpoints, search and options that change rows): pick another --out or pass --overwrite"
        )
    if intact < sum(map(len, lines)):
        print(
            f"warning: {episodes_file}: the last line is torn ({sum(map(len, lines)) - intact} bytes, no complete "
            f"row); dropping it, its episode runs again",
            file=sys.stderr,
        )
        with open(episodes_file, "r+b") as f:
            f.truncate(intact)
    elif lines and not lines[-1].endswith(b"\n"):  # a complete last row whose newline was lost
        with open(episodes_file, "ab") as f:
            f.write(b"\n")
    return {row["index"]: row for row in rows}


def claim(out: Path, run_key: dict, resume: bool, overwrite: bool, rows_name: str = "episodes.jsonl") -> dict:
    """The rows a run into `out` starts from: those of the run it continues (`resume`), else none. A folder
    that holds rows is refused (a ValueError in one line) unless `resume` or `overwrite`, which removes
    the earlier run's rows and records first, so nothing of two runs is ever mixed."""
    rows_file = out / rows_name
    held = rows_file.is_file() and rows_file.stat().st_size > 0
    if resume and overwrite:
        raise ValueError("--resume continues a run and --overwrite replaces it: pass one of them")
    if resume:
        return rows_to_resume(out, run_key)
    if held and not overwrite:
        raise ValueError(
            f"{out} holds another run's rows ({rows_name}); pass --resume to continue that run, --overwrite to "
            "replace it, or choose another --out"
        )
    if held:
        for name in (rows_name, "run.json", "summary.json", "table.md"):
            (out / name).unlink(missing_ok=True)
    return {}
